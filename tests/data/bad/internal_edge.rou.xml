<?xml version="1.0" encoding="UTF-8"?>
<!-- a route through an internal edge -->
<routes>
    <vType id="car" accel="2.6" decel="4.5" sigma="0.5" length="5" minGap="2.5" maxSpeed="13.9"/>
    <route id="r" edges="WC :C_0 CE"/>
</routes>
