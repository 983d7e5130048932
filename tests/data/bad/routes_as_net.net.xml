<?xml version="1.0"?>
<routes>
    <vType id="car"/>
</routes>
