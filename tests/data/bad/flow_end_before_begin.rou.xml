<?xml version="1.0" encoding="UTF-8"?>
<!-- a flow that ends before it begins -->
<routes>
    <vType id="car" accel="2.6" decel="4.5" sigma="0.5" length="5" minGap="2.5" maxSpeed="13.9"/>
    <flow id="f" type="car" begin="100" end="10" period="2" from="WC" to="CE"/>
</routes>
