<?xml version="1.0" encoding="UTF-8"?>
<!-- period and vehsPerHour together -->
<routes>
    <vType id="car" accel="2.6" decel="4.5" sigma="0.5" length="5" minGap="2.5" maxSpeed="13.9"/>
    <flow id="f" type="car" begin="0" end="100" period="2" vehsPerHour="100" from="WC" to="CE"/>
</routes>
