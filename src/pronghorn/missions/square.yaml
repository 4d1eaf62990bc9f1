# Walk a 1 m square at a trot, lowering mu for the last side (a demonstration mission).
name: square
on_failure: abort
steps:
  - gait: trot
  - walk: {distance: 1.0, speed: 0.3}
  - turn: {deg: 90, rate: 0.4}
  - walk: {distance: 1.0, speed: 0.3}
  - turn: {deg: 90, rate: 0.4}
  - walk: {distance: 1.0, speed: 0.3}
  - turn: {deg: 90, rate: 0.4}
  - mu: 0.3
  - walk: {distance: 1.0, speed: 0.3}
  - stand: {}
