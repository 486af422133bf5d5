manipulator:
  solver: analytic
  reason: OPW geometry derived from the chain and verified by FK
  tip_link: tool0
  opw_parameters:
    a1: 0.04
    c1: 0.33
    c2: 0.345
    a2: -0.04
    c3: 0.34
    b: 0.0
    c4: 0.08
    sign_corrections: [1.0, 1.0, -1.0, 1.0, 1.0, 1.0]
