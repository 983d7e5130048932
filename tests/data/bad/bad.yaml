scenarios:
  left_turn:
    net: [networks/left_turn.net.xml
    max_steps: 400
