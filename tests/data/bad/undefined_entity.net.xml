<?xml version="1.0"?>
<net version="1.20">
    <location netOffset="&offset;"/>
</net>
