# Setpoint profile publisher (node pressure_profile).
# '/**/' gives the section to this node in any namespace (launch's namespace:=, -r __ns:=)
/**/pressure_profile:
  ros__parameters:
    case: violent                 # a profile in config/profiles/ (mild, violent, press_cycle) or 'file'
    profile_file: ""              # used when case is 'file'
