<?xml version="1.0" encoding="UTF-8"?>

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="-200.00,0.00,200.00,150.00" origBoundary="-200.00,0.00,200.00,150.00" projParameter="!"/>

    <edge id=":C_0" function="internal">
        <lane id=":C_0_0" index="0" speed="6.51" length="9.03" shape="-1.60,13.60 -1.95,11.15 -3.00,9.40 -4.75,8.35 -7.20,8.00"/>
    </edge>
    <edge id=":C_1" function="internal">
        <lane id=":C_1_0" index="0" speed="9.94" length="22.48" shape="-1.60,13.60 -1.05,5.55 0.60,-0.20 3.35,-3.65 7.20,-4.80"/>
        <lane id=":C_1_1" index="1" speed="9.32" length="19.63" shape="-1.60,13.60 -1.05,6.95 0.60,2.20 3.35,-0.65 7.20,-1.60"/>
    </edge>
    <edge id=":C_3" function="internal">
        <lane id=":C_3_0" index="0" speed="6.51" length="9.03" shape="7.20,8.00 4.75,8.35 3.00,9.40 1.95,11.15 1.60,13.60"/>
    </edge>
    <edge id=":C_4" function="internal">
        <lane id=":C_4_0" index="0" speed="13.89" length="14.40" shape="7.20,8.00 -7.20,8.00"/>
        <lane id=":C_4_1" index="1" speed="13.89" length="14.40" shape="7.20,4.80 -7.20,4.80"/>
        <lane id=":C_4_2" index="2" speed="13.89" length="14.40" shape="7.20,1.60 -7.20,1.60"/>
    </edge>
    <edge id=":C_7" function="internal">
        <lane id=":C_7_0" index="0" speed="13.89" length="14.40" shape="-7.20,-8.00 7.20,-8.00"/>
        <lane id=":C_7_1" index="1" speed="13.89" length="14.40" shape="-7.20,-4.80 7.20,-4.80"/>
        <lane id=":C_7_2" index="2" speed="13.89" length="14.40" shape="-7.20,-1.60 7.20,-1.60"/>
    </edge>
    <edge id=":C_10" function="internal">
        <lane id=":C_10_0" index="0" speed="9.32" length="3.03" shape="-7.20,-1.60 -4.26,-0.87"/>
    </edge>
    <edge id=":C_11" function="internal">
        <lane id=":C_11_0" index="0" speed="9.32" length="16.60" shape="-4.26,-0.87 -3.35,-0.65 -0.60,2.20 1.05,6.95 1.60,13.60"/>
    </edge>

    <edge id="east_in" from="E" to="C" priority="3">
        <lane id="east_in_0" index="0" speed="13.89" length="192.80" shape="200.00,8.00 7.20,8.00"/>
        <lane id="east_in_1" index="1" speed="13.89" length="192.80" shape="200.00,4.80 7.20,4.80"/>
        <lane id="east_in_2" index="2" speed="13.89" length="192.80" shape="200.00,1.60 7.20,1.60"/>
    </edge>
    <edge id="east_out" from="C" to="E" priority="3">
        <lane id="east_out_0" index="0" speed="13.89" length="192.80" shape="7.20,-8.00 200.00,-8.00"/>
        <lane id="east_out_1" index="1" speed="13.89" length="192.80" shape="7.20,-4.80 200.00,-4.80"/>
        <lane id="east_out_2" index="2" speed="13.89" length="192.80" shape="7.20,-1.60 200.00,-1.60"/>
    </edge>
    <edge id="north_in" from="N" to="C" priority="1">
        <lane id="north_in_0" index="0" speed="13.89" length="136.40" shape="-1.60,150.00 -1.60,13.60"/>
    </edge>
    <edge id="north_out" from="C" to="N" priority="1">
        <lane id="north_out_0" index="0" speed="13.89" length="136.40" shape="1.60,13.60 1.60,150.00"/>
    </edge>
    <edge id="west_in" from="W" to="C" priority="3">
        <lane id="west_in_0" index="0" speed="13.89" length="192.80" shape="-200.00,-8.00 -7.20,-8.00"/>
        <lane id="west_in_1" index="1" speed="13.89" length="192.80" shape="-200.00,-4.80 -7.20,-4.80"/>
        <lane id="west_in_2" index="2" speed="13.89" length="192.80" shape="-200.00,-1.60 -7.20,-1.60"/>
    </edge>
    <edge id="west_out" from="C" to="W" priority="3">
        <lane id="west_out_0" index="0" speed="13.89" length="192.80" shape="-7.20,8.00 -200.00,8.00"/>
        <lane id="west_out_1" index="1" speed="13.89" length="192.80" shape="-7.20,4.80 -200.00,4.80"/>
        <lane id="west_out_2" index="2" speed="13.89" length="192.80" shape="-7.20,1.60 -200.00,1.60"/>
    </edge>

    <junction id="C" type="priority" x="0.00" y="0.00" incLanes="north_in_0 east_in_0 east_in_1 east_in_2 west_in_0 west_in_1 west_in_2" intLanes=":C_0_0 :C_1_0 :C_1_1 :C_3_0 :C_4_0 :C_4_1 :C_4_2 :C_7_0 :C_7_1 :C_7_2 :C_11_0" shape="-3.20,13.60 3.20,13.60 3.64,11.38 4.20,10.60 4.98,10.04 5.98,9.71 7.20,9.60 7.20,-9.60 -7.20,-9.60 -7.20,9.60 -4.98,10.04 -4.20,10.60 -3.64,11.38 -3.31,12.38">
        <request index="0"  response="00001110000" foes="00001110000" cont="0"/>
        <request index="1"  response="11111110000" foes="11111110000" cont="0"/>
        <request index="2"  response="11111110000" foes="11111110000" cont="0"/>
        <request index="3"  response="00000000000" foes="10000000000" cont="0"/>
        <request index="4"  response="00000000000" foes="10000000111" cont="0"/>
        <request index="5"  response="00000000000" foes="10000000111" cont="0"/>
        <request index="6"  response="00000000000" foes="10000000111" cont="0"/>
        <request index="7"  response="00000000000" foes="00000000110" cont="0"/>
        <request index="8"  response="00000000000" foes="00000000110" cont="0"/>
        <request index="9"  response="00000000000" foes="00000000110" cont="0"/>
        <request index="10" response="00001111000" foes="00001111110" cont="1"/>
    </junction>
    <junction id="E" type="dead_end" x="200.00" y="0.00" incLanes="east_out_0 east_out_1 east_out_2" intLanes="" shape="200.00,0.00 200.00,-9.60 200.00,0.00"/>
    <junction id="N" type="dead_end" x="0.00" y="150.00" incLanes="north_out_0" intLanes="" shape="0.00,150.00 3.20,150.00 0.00,150.00"/>
    <junction id="W" type="dead_end" x="-200.00" y="0.00" incLanes="west_out_0 west_out_1 west_out_2" intLanes="" shape="-200.00,0.00 -200.00,9.60 -200.00,0.00"/>

    <junction id=":C_11_0" type="internal" x="-4.26" y="-0.87" incLanes=":C_10_0 east_in_0 east_in_1 east_in_2" intLanes=":C_1_0 :C_1_1 :C_3_0 :C_4_0 :C_4_1 :C_4_2"/>

    <connection from="east_in" to="north_out" fromLane="0" toLane="0" via=":C_3_0" dir="r" state="M"/>
    <connection from="east_in" to="west_out" fromLane="0" toLane="0" via=":C_4_0" dir="s" state="M"/>
    <connection from="east_in" to="west_out" fromLane="1" toLane="1" via=":C_4_1" dir="s" state="M"/>
    <connection from="east_in" to="west_out" fromLane="2" toLane="2" via=":C_4_2" dir="s" state="M"/>
    <connection from="north_in" to="west_out" fromLane="0" toLane="0" via=":C_0_0" dir="r" state="m"/>
    <connection from="north_in" to="east_out" fromLane="0" toLane="1" via=":C_1_0" dir="l" state="m"/>
    <connection from="north_in" to="east_out" fromLane="0" toLane="2" via=":C_1_1" dir="l" state="m"/>
    <connection from="west_in" to="east_out" fromLane="0" toLane="0" via=":C_7_0" dir="s" state="M"/>
    <connection from="west_in" to="east_out" fromLane="1" toLane="1" via=":C_7_1" dir="s" state="M"/>
    <connection from="west_in" to="east_out" fromLane="2" toLane="2" via=":C_7_2" dir="s" state="M"/>
    <connection from="west_in" to="north_out" fromLane="2" toLane="0" via=":C_10_0" dir="l" state="m"/>

    <connection from=":C_0" to="west_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":C_1" to="east_out" fromLane="0" toLane="1" dir="l" state="M"/>
    <connection from=":C_1" to="east_out" fromLane="1" toLane="2" dir="l" state="M"/>
    <connection from=":C_3" to="north_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":C_4" to="west_out" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":C_4" to="west_out" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":C_4" to="west_out" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":C_7" to="east_out" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":C_7" to="east_out" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":C_7" to="east_out" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":C_10" to="north_out" fromLane="0" toLane="0" via=":C_11_0" dir="l" state="m"/>
    <connection from=":C_11" to="north_out" fromLane="0" toLane="0" dir="l" state="M"/>

</net>
