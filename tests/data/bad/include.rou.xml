<?xml version="1.0" encoding="UTF-8"?>
<!-- an include pulls in a file nobody checked -->
<routes>
    <vType id="car" accel="2.6" decel="4.5" sigma="0.5" length="5" minGap="2.5" maxSpeed="13.9"/>
    <include href="other.rou.xml"/>
</routes>
