<?xml version="1.0" encoding="UTF-8"?>
<!-- an empty routeDistribution -->
<routes>
    <vType id="car" accel="2.6" decel="4.5" sigma="0.5" length="5" minGap="2.5" maxSpeed="13.9"/>
    <routeDistribution id="d"/>
</routes>
