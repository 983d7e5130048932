<?xml version="1.0" encoding="UTF-8"?>
<!-- a trip to the island edge X, which no road reaches -->
<routes>
    <vType id="car" accel="2.6" decel="4.5" sigma="0.5" length="5" minGap="2.5" maxSpeed="13.9"/>
    <trip id="t" type="car" depart="0" from="WC" to="X"/>
</routes>
