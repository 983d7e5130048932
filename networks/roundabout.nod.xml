<?xml version="1.0" encoding="UTF-8"?>
<!-- Four-arm roundabout, one-lane ring of radius 25 m, yield on entry. Edit here, then `make nets`. -->
<nodes>
    <node id="RE" x="25.00" y="0.00" type="priority"/>
    <node id="RN" x="0.00" y="25.00" type="priority"/>
    <node id="RW" x="-25.00" y="0.00" type="priority"/>
    <node id="RS" x="0.00" y="-25.00" type="priority"/>
    <node id="W" x="-150.00" y="0.00" type="dead_end"/>
    <node id="E" x="150.00" y="0.00" type="dead_end"/>
    <node id="N" x="0.00" y="150.00" type="dead_end"/>
    <node id="S" x="0.00" y="-150.00" type="dead_end"/>
</nodes>
