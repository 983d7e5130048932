<html>
<body><p>Saved the web page instead of the file</p></body>
</html>
