# expect: the file must be a mapping of fields
- 1
- 2
