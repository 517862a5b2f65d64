# Same as default, with the paper's footnote remedy: angular-velocity limits on the joints.
defaults:
  - default
  - _self_
limits:
  angular_velocity: 2.0
