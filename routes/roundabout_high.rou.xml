<?xml version="1.0" encoding="UTF-8"?>
<!-- Background traffic for roundabout, high density. Random arrivals: each SUMO seed gives other traffic. -->
<routes>
    <!-- Driver types: speedFactor is drawn per vehicle; sigma = imperfection; impatience lets
         waiting drivers accept smaller gaps; jm* tune gap acceptance at junctions. -->
    <vTypeDistribution id="background">
        <vType id="calm" probability="0.35" accel="2.0" decel="4.5" sigma="0.3" minGap="3.0" tau="1.2"
               speedFactor="normc(0.9,0.1,0.6,1.2)" impatience="0.0" jmTimegapMinor="1.5"/>
        <vType id="normal" probability="0.4" accel="2.6" decel="4.5" sigma="0.5" minGap="2.5" tau="1.0"
               speedFactor="normc(1.0,0.1,0.7,1.3)" impatience="0.2" jmTimegapMinor="1.0"/>
        <vType id="aggressive" probability="0.15" accel="3.2" decel="5.0" sigma="0.6" minGap="1.5" tau="0.8"
               speedFactor="normc(1.15,0.1,0.9,1.4)" impatience="0.6" jmTimegapMinor="0.6"/>
        <vType id="van" probability="0.1" vClass="delivery" length="6.5" width="2.1" accel="1.6" decel="4.0"
               sigma="0.4" minGap="2.5" tau="1.2" speedFactor="normc(0.9,0.1,0.7,1.1)" impatience="0.1"/>
    </vTypeDistribution>
    <!-- high density: probability = chance of a departure per second on each origin-destination pair -->
    <flow id="west_in__south_out" type="background" from="west_in" to="south_out" begin="0" end="3600" probability="0.043" departLane="best" departSpeed="max"/>
    <flow id="west_in__east_out" type="background" from="west_in" to="east_out" begin="0" end="3600" probability="0.043" departLane="best" departSpeed="max"/>
    <flow id="west_in__north_out" type="background" from="west_in" to="north_out" begin="0" end="3600" probability="0.043" departLane="best" departSpeed="max"/>
    <flow id="south_in__west_out" type="background" from="south_in" to="west_out" begin="0" end="3600" probability="0.043" departLane="best" departSpeed="max"/>
    <flow id="south_in__east_out" type="background" from="south_in" to="east_out" begin="0" end="3600" probability="0.043" departLane="best" departSpeed="max"/>
    <flow id="south_in__north_out" type="background" from="south_in" to="north_out" begin="0" end="3600" probability="0.043" departLane="best" departSpeed="max"/>
    <flow id="east_in__west_out" type="background" from="east_in" to="west_out" begin="0" end="3600" probability="0.043" departLane="best" departSpeed="max"/>
    <flow id="east_in__south_out" type="background" from="east_in" to="south_out" begin="0" end="3600" probability="0.043" departLane="best" departSpeed="max"/>
    <flow id="east_in__north_out" type="background" from="east_in" to="north_out" begin="0" end="3600" probability="0.043" departLane="best" departSpeed="max"/>
    <flow id="north_in__west_out" type="background" from="north_in" to="west_out" begin="0" end="3600" probability="0.043" departLane="best" departSpeed="max"/>
    <flow id="north_in__south_out" type="background" from="north_in" to="south_out" begin="0" end="3600" probability="0.043" departLane="best" departSpeed="max"/>
    <flow id="north_in__east_out" type="background" from="north_in" to="east_out" begin="0" end="3600" probability="0.043" departLane="best" departSpeed="max"/>
</routes>
