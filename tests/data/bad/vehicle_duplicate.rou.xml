<?xml version="1.0" encoding="UTF-8"?>
<!-- two vehicles called v -->
<routes>
    <vType id="car" accel="2.6" decel="4.5" sigma="0.5" length="5" minGap="2.5" maxSpeed="13.9"/>
    <route id="r" edges="WC CE"/>
    <vehicle id="v" depart="0" route="r"/>
    <vehicle id="v" depart="1" route="r"/>
</routes>
