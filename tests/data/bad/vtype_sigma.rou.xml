<?xml version="1.0" encoding="UTF-8"?>
<!-- sigma out of [0,1] -->
<routes>
    <vType id="car" accel="2.6" decel="4.5" sigma="0.5" length="5" minGap="2.5" maxSpeed="13.9"/>
    <vType id="bad" sigma="1.5"/>
</routes>
