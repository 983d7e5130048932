<?xml version="1.0" encoding="UTF-8"?>
<!-- The roundabout net with two circulating lanes (a distribution shift of experiments/shifts.yaml, for
     evaluation only). Arms: one lane each way. Ring: two lanes, counter-clockwise, declared as a
     roundabout so entries yield. Nodes: roundabout.nod.xml. -->
<edges>
    <edge id="west_in" from="W" to="RW" priority="1" numLanes="1" speed="13.89"/>
    <edge id="west_out" from="RW" to="W" priority="1" numLanes="1" speed="13.89"/>
    <edge id="east_in" from="E" to="RE" priority="1" numLanes="1" speed="13.89"/>
    <edge id="east_out" from="RE" to="E" priority="1" numLanes="1" speed="13.89"/>
    <edge id="north_in" from="N" to="RN" priority="1" numLanes="1" speed="13.89"/>
    <edge id="north_out" from="RN" to="N" priority="1" numLanes="1" speed="13.89"/>
    <edge id="south_in" from="S" to="RS" priority="1" numLanes="1" speed="13.89"/>
    <edge id="south_out" from="RS" to="S" priority="1" numLanes="1" speed="13.89"/>
    <edge id="ring_se" from="RS" to="RE" priority="2" numLanes="2" speed="8.33" shape="-0.00,-25.00 6.47,-24.15 12.50,-21.65 17.68,-17.68 21.65,-12.50 24.15,-6.47 25.00,-0.00"/>
    <edge id="ring_en" from="RE" to="RN" priority="2" numLanes="2" speed="8.33" shape="25.00,0.00 24.15,6.47 21.65,12.50 17.68,17.68 12.50,21.65 6.47,24.15 0.00,25.00"/>
    <edge id="ring_nw" from="RN" to="RW" priority="2" numLanes="2" speed="8.33" shape="0.00,25.00 -6.47,24.15 -12.50,21.65 -17.68,17.68 -21.65,12.50 -24.15,6.47 -25.00,0.00"/>
    <edge id="ring_ws" from="RW" to="RS" priority="2" numLanes="2" speed="8.33" shape="-25.00,0.00 -24.15,-6.47 -21.65,-12.50 -17.68,-17.68 -12.50,-21.65 -6.47,-24.15 -0.00,-25.00"/>
    <roundabout nodes="RS RE RN RW" edges="ring_se ring_en ring_nw ring_ws"/>
</edges>
