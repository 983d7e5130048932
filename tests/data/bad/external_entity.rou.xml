<?xml version="1.0"?>
<!DOCTYPE routes [ <!ENTITY xxe SYSTEM "file:///etc/passwd"> ]>
<routes>
    <vType id="&xxe;"/>
</routes>
