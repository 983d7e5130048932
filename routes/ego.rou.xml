<?xml version="1.0" encoding="UTF-8"?>
<!-- The ego vehicle's type. Its route comes from experiments/scenarios.yaml and is added at reset. -->
<routes>
    <vType id="ego_type" length="4.5" width="1.8" accel="3.0" decel="6.0" emergencyDecel="9.0"
           maxSpeed="10.0" sigma="0.0" minGap="2.5" color="1,0,0"
           impatience="1.0" jmTimegapMinor="0.8"/>
</routes>
