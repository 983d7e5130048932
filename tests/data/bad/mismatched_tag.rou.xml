<routes>
    <vType id="car">
    <route id="r" edges="WC CE"/>
</routes>
