manipulator:
  solver: analytic
  reason: OPW geometry derived from the chain and verified by FK
  tip_link: tool0
  opw_parameters:
    a1: 0.15
    c1: 0.4865
    c2: 0.475
    a2: 0.0
    c3: 0.6
    b: 0.0
    c4: 0.065
    sign_corrections: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
