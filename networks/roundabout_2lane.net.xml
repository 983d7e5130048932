<?xml version="1.0" encoding="UTF-8"?>

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="-150.00,-150.00,150.00,150.00" origBoundary="-150.00,-150.00,150.00,150.00" projParameter="!"/>

    <edge id=":RE_0" function="internal">
        <lane id=":RE_0_0" index="0" speed="6.53" length="8.20" shape="34.54,1.60 32.35,1.90 30.70,2.82 29.58,4.34 28.99,6.47"/>
    </edge>
    <edge id=":RE_1" function="internal">
        <lane id=":RE_1_0" index="0" speed="6.53" length="8.20" shape="28.99,-6.47 29.58,-4.34 30.70,-2.82 32.35,-1.90 34.54,-1.60"/>
    </edge>
    <edge id=":RE_2" function="internal">
        <lane id=":RE_2_0" index="0" speed="8.33" length="12.59" shape="28.99,-6.47 29.47,-2.64 29.62,0.00 29.47,2.64 28.99,6.47"/>
        <lane id=":RE_2_1" index="1" speed="8.33" length="12.59" shape="25.82,-6.05 26.26,-2.47 26.41,0.00 26.26,2.47 25.82,6.05"/>
    </edge>
    <edge id=":RN_0" function="internal">
        <lane id=":RN_0_0" index="0" speed="6.53" length="8.20" shape="-1.60,34.54 -1.90,32.35 -2.82,30.70 -4.34,29.58 -6.47,28.99"/>
    </edge>
    <edge id=":RN_1" function="internal">
        <lane id=":RN_1_0" index="0" speed="6.53" length="8.20" shape="6.47,28.99 4.34,29.58 2.82,30.70 1.90,32.35 1.60,34.54"/>
    </edge>
    <edge id=":RN_2" function="internal">
        <lane id=":RN_2_0" index="0" speed="8.33" length="12.59" shape="6.47,28.99 2.64,29.47 -0.00,29.62 -2.64,29.47 -6.47,28.99"/>
        <lane id=":RN_2_1" index="1" speed="8.33" length="12.59" shape="6.05,25.82 2.47,26.26 -0.00,26.41 -2.47,26.26 -6.05,25.82"/>
    </edge>
    <edge id=":RS_0" function="internal">
        <lane id=":RS_0_0" index="0" speed="6.53" length="8.20" shape="1.60,-34.54 1.90,-32.35 2.82,-30.70 4.34,-29.58 6.47,-28.99"/>
    </edge>
    <edge id=":RS_1" function="internal">
        <lane id=":RS_1_0" index="0" speed="6.53" length="8.20" shape="-6.47,-28.99 -4.34,-29.58 -2.82,-30.70 -1.90,-32.35 -1.60,-34.54"/>
    </edge>
    <edge id=":RS_2" function="internal">
        <lane id=":RS_2_0" index="0" speed="8.33" length="12.59" shape="-6.47,-28.99 -2.64,-29.47 0.00,-29.62 2.64,-29.47 6.47,-28.99"/>
        <lane id=":RS_2_1" index="1" speed="8.33" length="12.59" shape="-6.05,-25.82 -2.47,-26.26 0.00,-26.41 2.47,-26.26 6.05,-25.82"/>
    </edge>
    <edge id=":RW_0" function="internal">
        <lane id=":RW_0_0" index="0" speed="6.53" length="8.20" shape="-28.99,6.47 -29.58,4.34 -30.70,2.82 -32.35,1.90 -34.54,1.60"/>
    </edge>
    <edge id=":RW_1" function="internal">
        <lane id=":RW_1_0" index="0" speed="8.33" length="12.59" shape="-28.99,6.47 -29.47,2.64 -29.62,-0.00 -29.47,-2.64 -28.99,-6.47"/>
        <lane id=":RW_1_1" index="1" speed="8.33" length="12.59" shape="-25.82,6.05 -26.26,2.47 -26.41,-0.00 -26.26,-2.47 -25.82,-6.05"/>
    </edge>
    <edge id=":RW_3" function="internal">
        <lane id=":RW_3_0" index="0" speed="6.53" length="8.20" shape="-34.54,-1.60 -32.35,-1.90 -30.70,-2.82 -29.58,-4.34 -28.99,-6.47"/>
    </edge>

    <edge id="east_in" from="E" to="RE" priority="1">
        <lane id="east_in_0" index="0" speed="13.89" length="115.46" shape="150.00,1.60 34.54,1.60"/>
    </edge>
    <edge id="east_out" from="RE" to="E" priority="1">
        <lane id="east_out_0" index="0" speed="13.89" length="115.46" shape="34.54,-1.60 150.00,-1.60"/>
    </edge>
    <edge id="north_in" from="N" to="RN" priority="1">
        <lane id="north_in_0" index="0" speed="13.89" length="115.46" shape="-1.60,150.00 -1.60,34.54"/>
    </edge>
    <edge id="north_out" from="RN" to="N" priority="1">
        <lane id="north_out_0" index="0" speed="13.89" length="115.46" shape="1.60,34.54 1.60,150.00"/>
    </edge>
    <edge id="ring_en" from="RE" to="RN" priority="2" shape="25.00,0.00 24.15,6.47 21.65,12.50 17.68,17.68 12.50,21.65 6.47,24.15 0.00,25.00">
        <lane id="ring_en_0" index="0" speed="8.33" length="31.58" shape="28.99,6.47 28.83,7.72 25.84,14.92 21.10,21.10 14.92,25.84 7.72,28.83 6.47,28.99"/>
        <lane id="ring_en_1" index="1" speed="8.33" length="31.58" shape="25.82,6.05 25.71,6.89 23.05,13.31 18.82,18.82 13.31,23.05 6.89,25.71 6.05,25.82"/>
    </edge>
    <edge id="ring_nw" from="RN" to="RW" priority="2" shape="0.00,25.00 -6.47,24.15 -12.50,21.65 -17.68,17.68 -21.65,12.50 -24.15,6.47 -25.00,0.00">
        <lane id="ring_nw_0" index="0" speed="8.33" length="31.58" shape="-6.47,28.99 -7.72,28.83 -14.92,25.84 -21.10,21.10 -25.84,14.92 -28.83,7.72 -28.99,6.47"/>
        <lane id="ring_nw_1" index="1" speed="8.33" length="31.58" shape="-6.05,25.82 -6.89,25.71 -13.31,23.05 -18.82,18.82 -23.05,13.31 -25.71,6.89 -25.82,6.05"/>
    </edge>
    <edge id="ring_se" from="RS" to="RE" priority="2" shape="0.00,-25.00 6.47,-24.15 12.50,-21.65 17.68,-17.68 21.65,-12.50 24.15,-6.47 25.00,0.00">
        <lane id="ring_se_0" index="0" speed="8.33" length="31.58" shape="6.47,-28.99 7.72,-28.83 14.92,-25.84 21.10,-21.10 25.84,-14.92 28.83,-7.72 28.99,-6.47"/>
        <lane id="ring_se_1" index="1" speed="8.33" length="31.58" shape="6.05,-25.82 6.89,-25.71 13.31,-23.05 18.82,-18.82 23.05,-13.31 25.71,-6.89 25.82,-6.05"/>
    </edge>
    <edge id="ring_ws" from="RW" to="RS" priority="2" shape="-25.00,0.00 -24.15,-6.47 -21.65,-12.50 -17.68,-17.68 -12.50,-21.65 -6.47,-24.15 0.00,-25.00">
        <lane id="ring_ws_0" index="0" speed="8.33" length="31.58" shape="-28.99,-6.47 -28.83,-7.72 -25.84,-14.92 -21.10,-21.10 -14.92,-25.84 -7.72,-28.83 -6.47,-28.99"/>
        <lane id="ring_ws_1" index="1" speed="8.33" length="31.58" shape="-25.82,-6.05 -25.71,-6.89 -23.05,-13.31 -18.82,-18.82 -13.31,-23.05 -6.89,-25.71 -6.05,-25.82"/>
    </edge>
    <edge id="south_in" from="S" to="RS" priority="1">
        <lane id="south_in_0" index="0" speed="13.89" length="115.46" shape="1.60,-150.00 1.60,-34.54"/>
    </edge>
    <edge id="south_out" from="RS" to="S" priority="1">
        <lane id="south_out_0" index="0" speed="13.89" length="115.46" shape="-1.60,-34.54 -1.60,-150.00"/>
    </edge>
    <edge id="west_in" from="W" to="RW" priority="1">
        <lane id="west_in_0" index="0" speed="13.89" length="115.46" shape="-150.00,-1.60 -34.54,-1.60"/>
    </edge>
    <edge id="west_out" from="RW" to="W" priority="1">
        <lane id="west_out_0" index="0" speed="13.89" length="115.46" shape="-34.54,1.60 -150.00,1.60"/>
    </edge>

    <junction id="E" type="dead_end" x="150.00" y="0.00" incLanes="east_out_0" intLanes="" shape="150.00,0.00 150.00,-3.20 150.00,0.00"/>
    <junction id="N" type="dead_end" x="0.00" y="150.00" incLanes="north_out_0" intLanes="" shape="0.00,150.00 3.20,150.00 0.00,150.00"/>
    <junction id="RE" type="priority" x="25.00" y="0.00" incLanes="east_in_0 ring_se_0 ring_se_1" intLanes=":RE_0_0 :RE_1_0 :RE_2_0 :RE_2_1" shape="34.54,3.20 34.54,-3.20 32.54,-3.59 31.80,-4.07 31.22,-4.75 30.81,-5.62 30.58,-6.68 24.23,-5.85 24.55,-3.37 24.74,-1.53 24.80,-0.00 24.74,1.53 24.55,3.37 24.23,5.85 30.58,6.68 31.22,4.75 31.80,4.07 32.54,3.59 33.46,3.30">
        <request index="0" response="0100" foes="0100" cont="0"/>
        <request index="1" response="0000" foes="0000" cont="0"/>
        <request index="2" response="0000" foes="0001" cont="0"/>
        <request index="3" response="0000" foes="0000" cont="0"/>
    </junction>
    <junction id="RN" type="priority" x="0.00" y="25.00" incLanes="north_in_0 ring_en_0 ring_en_1" intLanes=":RN_0_0 :RN_1_0 :RN_2_0 :RN_2_1" shape="-3.20,34.54 3.20,34.54 3.59,32.54 4.07,31.80 4.75,31.22 5.62,30.81 6.68,30.58 5.85,24.23 3.37,24.55 1.53,24.74 0.00,24.80 -1.53,24.74 -3.37,24.55 -5.85,24.23 -6.68,30.58 -4.75,31.22 -4.07,31.80 -3.59,32.54 -3.30,33.46">
        <request index="0" response="0100" foes="0100" cont="0"/>
        <request index="1" response="0000" foes="0000" cont="0"/>
        <request index="2" response="0000" foes="0001" cont="0"/>
        <request index="3" response="0000" foes="0000" cont="0"/>
    </junction>
    <junction id="RS" type="priority" x="0.00" y="-25.00" incLanes="south_in_0 ring_ws_0 ring_ws_1" intLanes=":RS_0_0 :RS_1_0 :RS_2_0 :RS_2_1" shape="5.85,-24.23 6.68,-30.58 4.75,-31.22 4.07,-31.80 3.59,-32.54 3.30,-33.46 3.20,-34.54 -3.20,-34.54 -3.59,-32.54 -4.07,-31.80 -4.75,-31.22 -5.62,-30.81 -6.68,-30.58 -5.85,-24.23 -3.37,-24.55 -1.53,-24.74 -0.00,-24.80 1.53,-24.74 3.37,-24.55">
        <request index="0" response="0100" foes="0100" cont="0"/>
        <request index="1" response="0000" foes="0000" cont="0"/>
        <request index="2" response="0000" foes="0001" cont="0"/>
        <request index="3" response="0000" foes="0000" cont="0"/>
    </junction>
    <junction id="RW" type="priority" x="-25.00" y="0.00" incLanes="ring_nw_0 ring_nw_1 west_in_0" intLanes=":RW_0_0 :RW_1_0 :RW_1_1 :RW_3_0" shape="-30.58,6.68 -24.23,5.85 -24.55,3.37 -24.74,1.53 -24.80,0.00 -24.74,-1.53 -24.55,-3.37 -24.23,-5.85 -30.58,-6.68 -31.22,-4.75 -31.80,-4.07 -32.54,-3.59 -33.46,-3.30 -34.54,-3.20 -34.54,3.20 -32.54,3.59 -31.80,4.07 -31.22,4.75 -30.81,5.62">
        <request index="0" response="0000" foes="0000" cont="0"/>
        <request index="1" response="0000" foes="1000" cont="0"/>
        <request index="2" response="0000" foes="0000" cont="0"/>
        <request index="3" response="0010" foes="0010" cont="0"/>
    </junction>
    <junction id="S" type="dead_end" x="0.00" y="-150.00" incLanes="south_out_0" intLanes="" shape="0.00,-150.00 -3.20,-150.00 0.00,-150.00"/>
    <junction id="W" type="dead_end" x="-150.00" y="0.00" incLanes="west_out_0" intLanes="" shape="-150.00,0.00 -150.00,3.20 -150.00,0.00"/>

    <connection from="east_in" to="ring_en" fromLane="0" toLane="0" via=":RE_0_0" dir="r" state="m" visibility="9.00"/>
    <connection from="north_in" to="ring_nw" fromLane="0" toLane="0" via=":RN_0_0" dir="r" state="m" visibility="9.00"/>
    <connection from="ring_en" to="north_out" fromLane="0" toLane="0" via=":RN_1_0" dir="r" state="M"/>
    <connection from="ring_en" to="ring_nw" fromLane="0" toLane="0" via=":RN_2_0" dir="s" state="M"/>
    <connection from="ring_en" to="ring_nw" fromLane="1" toLane="1" via=":RN_2_1" dir="s" state="M"/>
    <connection from="ring_nw" to="west_out" fromLane="0" toLane="0" via=":RW_0_0" dir="r" state="M"/>
    <connection from="ring_nw" to="ring_ws" fromLane="0" toLane="0" via=":RW_1_0" dir="s" state="M"/>
    <connection from="ring_nw" to="ring_ws" fromLane="1" toLane="1" via=":RW_1_1" dir="s" state="M"/>
    <connection from="ring_se" to="east_out" fromLane="0" toLane="0" via=":RE_1_0" dir="r" state="M"/>
    <connection from="ring_se" to="ring_en" fromLane="0" toLane="0" via=":RE_2_0" dir="s" state="M"/>
    <connection from="ring_se" to="ring_en" fromLane="1" toLane="1" via=":RE_2_1" dir="s" state="M"/>
    <connection from="ring_ws" to="south_out" fromLane="0" toLane="0" via=":RS_1_0" dir="r" state="M"/>
    <connection from="ring_ws" to="ring_se" fromLane="0" toLane="0" via=":RS_2_0" dir="s" state="M"/>
    <connection from="ring_ws" to="ring_se" fromLane="1" toLane="1" via=":RS_2_1" dir="s" state="M"/>
    <connection from="south_in" to="ring_se" fromLane="0" toLane="0" via=":RS_0_0" dir="r" state="m" visibility="9.00"/>
    <connection from="west_in" to="ring_ws" fromLane="0" toLane="0" via=":RW_3_0" dir="r" state="m" visibility="9.00"/>

    <connection from=":RE_0" to="ring_en" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":RE_1" to="east_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":RE_2" to="ring_en" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":RE_2" to="ring_en" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":RN_0" to="ring_nw" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":RN_1" to="north_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":RN_2" to="ring_nw" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":RN_2" to="ring_nw" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":RS_0" to="ring_se" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":RS_1" to="south_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":RS_2" to="ring_se" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":RS_2" to="ring_se" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":RW_0" to="west_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":RW_1" to="ring_ws" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":RW_1" to="ring_ws" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":RW_3" to="ring_ws" fromLane="0" toLane="0" dir="r" state="M"/>

    <roundabout nodes="RE RN RS RW" edges="ring_en ring_nw ring_se ring_ws"/>

</net>
