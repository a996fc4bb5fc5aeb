kind: dice
