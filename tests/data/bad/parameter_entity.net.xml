<?xml version="1.0"?>
<!DOCTYPE net [ <!ENTITY % remote SYSTEM "http://example.invalid/evil.dtd"> %remote; ]>
<net version="1.20"/>
