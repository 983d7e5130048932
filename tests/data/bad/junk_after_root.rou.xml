<routes>
</routes>
<routes>
</routes>
