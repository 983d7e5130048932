<?xml version="1.0" encoding="UTF-8"?>
<!-- The left_turn net with a three-lane main road (a distribution shift of experiments/shifts.yaml,
     for evaluation only): priority 3, three lanes each way. Secondary road: priority 1, one lane each
     way. Nodes: left_turn.nod.xml. -->
<edges>
    <edge id="west_in" from="W" to="C" priority="3" numLanes="3" speed="13.89"/>
    <edge id="west_out" from="C" to="W" priority="3" numLanes="3" speed="13.89"/>
    <edge id="east_in" from="E" to="C" priority="3" numLanes="3" speed="13.89"/>
    <edge id="east_out" from="C" to="E" priority="3" numLanes="3" speed="13.89"/>
    <edge id="north_in" from="N" to="C" priority="1" numLanes="1" speed="13.89"/>
    <edge id="north_out" from="C" to="N" priority="1" numLanes="1" speed="13.89"/>
</edges>
