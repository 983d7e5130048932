this is not a network
just some text a user saved by mistake
