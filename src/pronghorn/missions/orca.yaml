# The ORCA course (pronghorn.scenarios.orca), written by course_mission() for its parameters.
# (*) the paper's robot trotted there; after a trot the feet stand off their nominal places and
# a fore foot slid when it was put down after the push (measured: the torso yawed 13°), so the
# approach is a static walk.
# (**) 5 cm past the button's face: at 4 cm the foot stopped 9.8 mm in on seed 2, short of the
# 10 mm latch (the press force held under its 15 N threshold); at 5 cm it went 12.3 mm.
name: orca
on_failure: abort
on_link_lost: stop
steps:
  - gait: static_walk                        # to the side of the box (*), by its tag
  - approach: {marker: box, standoff: 0.680, lateral: 0.000, speed: 0.15}
  - gait: stand
  - prone_push: {strokes: 1}               # lie on the prongs, push the box out of the way
  - gait: trot
  - turn: {deg: 90, rate: 0.5}              # to the corridor
  - gait: static_walk
  - walk: {distance: 0.580, speed: 0.08, direction: -90}   # onto its centre line
  - walk: {distance: 3.110, speed: 0.1}   # up the slope onto the platform
  - gait: trot
  - turn: {deg: -90, rate: 0.5}             # in place at a trot
  - gait: static_walk
  # (no `mu` step before the ice: the robot finds its friction itself, estimation.friction)
  - approach: {marker: estop_button, standoff: 0.950, lateral: 0.250, speed: 0.1}
  - inspect: {}                             # the electrical box's hot component
  - approach: {marker: estop_button, standoff: 0.720, lateral: 0.250}
  - press: {marker: estop_button, depth: 0.05}   # on three legs, with the left-fore foot (**)
  - stand: {}
