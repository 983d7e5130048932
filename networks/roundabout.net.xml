<?xml version="1.0" encoding="UTF-8"?>

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="-150.00,-150.00,150.00,150.00" origBoundary="-150.00,-150.00,150.00,150.00" projParameter="!"/>

    <edge id=":RE_0" function="internal">
        <lane id=":RE_0_0" index="0" speed="6.53" length="8.20" shape="31.32,1.60 29.13,1.90 27.47,2.82 26.35,4.34 25.76,6.47"/>
    </edge>
    <edge id=":RE_1" function="internal">
        <lane id=":RE_1_0" index="0" speed="6.53" length="8.20" shape="25.76,-6.47 26.35,-4.34 27.47,-2.82 29.13,-1.90 31.32,-1.60"/>
    </edge>
    <edge id=":RE_2" function="internal">
        <lane id=":RE_2_0" index="0" speed="8.33" length="12.99" shape="25.76,-6.47 26.13,-3.05 26.25,0.00 26.13,3.05 25.76,6.47"/>
    </edge>
    <edge id=":RN_0" function="internal">
        <lane id=":RN_0_0" index="0" speed="6.53" length="8.20" shape="-1.60,31.32 -1.90,29.13 -2.82,27.47 -4.34,26.35 -6.47,25.76"/>
    </edge>
    <edge id=":RN_1" function="internal">
        <lane id=":RN_1_0" index="0" speed="6.53" length="8.20" shape="6.47,25.76 4.34,26.35 2.82,27.47 1.90,29.13 1.60,31.32"/>
    </edge>
    <edge id=":RN_2" function="internal">
        <lane id=":RN_2_0" index="0" speed="8.33" length="12.99" shape="6.47,25.76 3.05,26.13 -0.00,26.25 -3.05,26.13 -6.47,25.76"/>
    </edge>
    <edge id=":RS_0" function="internal">
        <lane id=":RS_0_0" index="0" speed="6.53" length="8.20" shape="1.60,-31.32 1.90,-29.13 2.82,-27.47 4.34,-26.35 6.47,-25.76"/>
    </edge>
    <edge id=":RS_1" function="internal">
        <lane id=":RS_1_0" index="0" speed="6.53" length="8.20" shape="-6.47,-25.76 -4.34,-26.35 -2.82,-27.47 -1.90,-29.13 -1.60,-31.32"/>
    </edge>
    <edge id=":RS_2" function="internal">
        <lane id=":RS_2_0" index="0" speed="8.33" length="12.99" shape="-6.47,-25.76 -3.05,-26.13 0.00,-26.25 3.05,-26.13 6.47,-25.76"/>
    </edge>
    <edge id=":RW_0" function="internal">
        <lane id=":RW_0_0" index="0" speed="6.53" length="8.20" shape="-25.76,6.47 -26.35,4.34 -27.47,2.82 -29.13,1.90 -31.32,1.60"/>
    </edge>
    <edge id=":RW_1" function="internal">
        <lane id=":RW_1_0" index="0" speed="8.33" length="12.99" shape="-25.76,6.47 -26.13,3.05 -26.25,-0.00 -26.13,-3.05 -25.76,-6.47"/>
    </edge>
    <edge id=":RW_2" function="internal">
        <lane id=":RW_2_0" index="0" speed="6.53" length="8.20" shape="-31.32,-1.60 -29.13,-1.90 -27.47,-2.82 -26.35,-4.34 -25.76,-6.47"/>
    </edge>

    <edge id="east_in" from="E" to="RE" priority="1">
        <lane id="east_in_0" index="0" speed="13.89" length="118.68" shape="150.00,1.60 31.32,1.60"/>
    </edge>
    <edge id="east_out" from="RE" to="E" priority="1">
        <lane id="east_out_0" index="0" speed="13.89" length="118.68" shape="31.32,-1.60 150.00,-1.60"/>
    </edge>
    <edge id="north_in" from="N" to="RN" priority="1">
        <lane id="north_in_0" index="0" speed="13.89" length="118.68" shape="-1.60,150.00 -1.60,31.32"/>
    </edge>
    <edge id="north_out" from="RN" to="N" priority="1">
        <lane id="north_out_0" index="0" speed="13.89" length="118.68" shape="1.60,31.32 1.60,150.00"/>
    </edge>
    <edge id="ring_en" from="RE" to="RN" priority="2" shape="25.00,0.00 24.15,6.47 21.65,12.50 17.68,17.68 12.50,21.65 6.47,24.15 0.00,25.00">
        <lane id="ring_en_0" index="0" speed="8.33" length="28.63" shape="25.76,6.47 25.71,6.89 23.05,13.31 18.82,18.82 13.31,23.05 6.89,25.71 6.47,25.76"/>
    </edge>
    <edge id="ring_nw" from="RN" to="RW" priority="2" shape="0.00,25.00 -6.47,24.15 -12.50,21.65 -17.68,17.68 -21.65,12.50 -24.15,6.47 -25.00,0.00">
        <lane id="ring_nw_0" index="0" speed="8.33" length="28.63" shape="-6.47,25.76 -6.89,25.71 -13.31,23.05 -18.82,18.82 -23.05,13.31 -25.71,6.89 -25.76,6.47"/>
    </edge>
    <edge id="ring_se" from="RS" to="RE" priority="2" shape="0.00,-25.00 6.47,-24.15 12.50,-21.65 17.68,-17.68 21.65,-12.50 24.15,-6.47 25.00,0.00">
        <lane id="ring_se_0" index="0" speed="8.33" length="28.63" shape="6.47,-25.76 6.89,-25.71 13.31,-23.05 18.82,-18.82 23.05,-13.31 25.71,-6.89 25.76,-6.47"/>
    </edge>
    <edge id="ring_ws" from="RW" to="RS" priority="2" shape="-25.00,0.00 -24.15,-6.47 -21.65,-12.50 -17.68,-17.68 -12.50,-21.65 -6.47,-24.15 0.00,-25.00">
        <lane id="ring_ws_0" index="0" speed="8.33" length="28.63" shape="-25.76,-6.47 -25.71,-6.89 -23.05,-13.31 -18.82,-18.82 -13.31,-23.05 -6.89,-25.71 -6.47,-25.76"/>
    </edge>
    <edge id="south_in" from="S" to="RS" priority="1">
        <lane id="south_in_0" index="0" speed="13.89" length="118.68" shape="1.60,-150.00 1.60,-31.32"/>
    </edge>
    <edge id="south_out" from="RS" to="S" priority="1">
        <lane id="south_out_0" index="0" speed="13.89" length="118.68" shape="-1.60,-31.32 -1.60,-150.00"/>
    </edge>
    <edge id="west_in" from="W" to="RW" priority="1">
        <lane id="west_in_0" index="0" speed="13.89" length="118.68" shape="-150.00,-1.60 -31.32,-1.60"/>
    </edge>
    <edge id="west_out" from="RW" to="W" priority="1">
        <lane id="west_out_0" index="0" speed="13.89" length="118.68" shape="-31.32,1.60 -150.00,1.60"/>
    </edge>

    <junction id="E" type="dead_end" x="150.00" y="0.00" incLanes="east_out_0" intLanes="" shape="150.00,0.00 150.00,-3.20 150.00,0.00"/>
    <junction id="N" type="dead_end" x="0.00" y="150.00" incLanes="north_out_0" intLanes="" shape="0.00,150.00 3.20,150.00 0.00,150.00"/>
    <junction id="RE" type="priority" x="25.00" y="0.00" incLanes="east_in_0 ring_se_0" intLanes=":RE_0_0 :RE_1_0 :RE_2_0" shape="31.32,3.20 31.32,-3.20 29.32,-3.59 28.57,-4.07 27.99,-4.75 27.59,-5.62 27.35,-6.68 24.18,-6.26 24.52,-3.61 24.72,-1.64 24.79,-0.00 24.72,1.64 24.52,3.61 24.18,6.26 27.35,6.68 27.99,4.75 28.57,4.07 29.32,3.59 30.23,3.30">
        <request index="0" response="100" foes="100" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="001" cont="0"/>
    </junction>
    <junction id="RN" type="priority" x="0.00" y="25.00" incLanes="north_in_0 ring_en_0" intLanes=":RN_0_0 :RN_1_0 :RN_2_0" shape="-3.20,31.32 3.20,31.32 3.59,29.32 4.07,28.57 4.75,27.99 5.62,27.59 6.68,27.35 6.26,24.18 3.61,24.52 1.64,24.72 0.00,24.79 -1.64,24.72 -3.61,24.52 -6.26,24.18 -6.68,27.35 -4.75,27.99 -4.07,28.57 -3.59,29.32 -3.30,30.23">
        <request index="0" response="100" foes="100" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="001" cont="0"/>
    </junction>
    <junction id="RS" type="priority" x="0.00" y="-25.00" incLanes="south_in_0 ring_ws_0" intLanes=":RS_0_0 :RS_1_0 :RS_2_0" shape="6.26,-24.18 6.68,-27.35 4.75,-27.99 4.07,-28.57 3.59,-29.32 3.30,-30.23 3.20,-31.32 -3.20,-31.32 -3.59,-29.32 -4.07,-28.57 -4.75,-27.99 -5.62,-27.59 -6.68,-27.35 -6.26,-24.18 -3.61,-24.52 -1.64,-24.72 -0.00,-24.79 1.64,-24.72 3.61,-24.52">
        <request index="0" response="100" foes="100" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="001" cont="0"/>
    </junction>
    <junction id="RW" type="priority" x="-25.00" y="0.00" incLanes="ring_nw_0 west_in_0" intLanes=":RW_0_0 :RW_1_0 :RW_2_0" shape="-27.35,6.68 -24.18,6.26 -24.52,3.61 -24.72,1.64 -24.79,0.00 -24.72,-1.64 -24.52,-3.61 -24.18,-6.26 -27.35,-6.68 -27.99,-4.75 -28.57,-4.07 -29.32,-3.59 -30.23,-3.30 -31.32,-3.20 -31.32,3.20 -29.32,3.59 -28.57,4.07 -27.99,4.75 -27.59,5.62">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="100" cont="0"/>
        <request index="2" response="010" foes="010" cont="0"/>
    </junction>
    <junction id="S" type="dead_end" x="0.00" y="-150.00" incLanes="south_out_0" intLanes="" shape="0.00,-150.00 -3.20,-150.00 0.00,-150.00"/>
    <junction id="W" type="dead_end" x="-150.00" y="0.00" incLanes="west_out_0" intLanes="" shape="-150.00,0.00 -150.00,3.20 -150.00,0.00"/>

    <connection from="east_in" to="ring_en" fromLane="0" toLane="0" via=":RE_0_0" dir="r" state="m" visibility="9.00"/>
    <connection from="north_in" to="ring_nw" fromLane="0" toLane="0" via=":RN_0_0" dir="r" state="m" visibility="9.00"/>
    <connection from="ring_en" to="north_out" fromLane="0" toLane="0" via=":RN_1_0" dir="r" state="M"/>
    <connection from="ring_en" to="ring_nw" fromLane="0" toLane="0" via=":RN_2_0" dir="s" state="M"/>
    <connection from="ring_nw" to="west_out" fromLane="0" toLane="0" via=":RW_0_0" dir="r" state="M"/>
    <connection from="ring_nw" to="ring_ws" fromLane="0" toLane="0" via=":RW_1_0" dir="s" state="M"/>
    <connection from="ring_se" to="east_out" fromLane="0" toLane="0" via=":RE_1_0" dir="r" state="M"/>
    <connection from="ring_se" to="ring_en" fromLane="0" toLane="0" via=":RE_2_0" dir="s" state="M"/>
    <connection from="ring_ws" to="south_out" fromLane="0" toLane="0" via=":RS_1_0" dir="r" state="M"/>
    <connection from="ring_ws" to="ring_se" fromLane="0" toLane="0" via=":RS_2_0" dir="s" state="M"/>
    <connection from="south_in" to="ring_se" fromLane="0" toLane="0" via=":RS_0_0" dir="r" state="m" visibility="9.00"/>
    <connection from="west_in" to="ring_ws" fromLane="0" toLane="0" via=":RW_2_0" dir="r" state="m" visibility="9.00"/>

    <connection from=":RE_0" to="ring_en" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":RE_1" to="east_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":RE_2" to="ring_en" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":RN_0" to="ring_nw" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":RN_1" to="north_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":RN_2" to="ring_nw" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":RS_0" to="ring_se" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":RS_1" to="south_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":RS_2" to="ring_se" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":RW_0" to="west_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":RW_1" to="ring_ws" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":RW_2" to="ring_ws" fromLane="0" toLane="0" dir="r" state="M"/>

    <roundabout nodes="RE RN RS RW" edges="ring_en ring_nw ring_se ring_ws"/>

</net>
