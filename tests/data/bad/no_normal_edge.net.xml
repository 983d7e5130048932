<net version="1.20">
    <junction id="J" type="dead_end" x="0" y="0"/>
</net>
