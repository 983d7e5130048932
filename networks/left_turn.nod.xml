<?xml version="1.0" encoding="UTF-8"?>
<!-- Unsignalised T-intersection: an east-west main road (2 lanes each way) and a secondary road
     to the north (1 lane each way). The ego comes from the west and turns left (north),
     across the oncoming westbound traffic. Edit here, then `make nets`. -->
<nodes>
    <node id="C" x="0.0" y="0.0" type="priority"/>
    <node id="W" x="-200.0" y="0.0" type="dead_end"/>
    <node id="E" x="200.0" y="0.0" type="dead_end"/>
    <node id="N" x="0.0" y="150.0" type="dead_end"/>
</nodes>
