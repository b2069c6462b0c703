# expect: line 3, column 8: not valid YAML: mapping values are not allowed here
name: x
  fleet: [1, 2
