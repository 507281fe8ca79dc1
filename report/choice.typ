// Part II's method, selected from Part I's results (the brief: select, based on the performance
// achieved in the first part, which method to use). Prose is ours; every number comes from
// data.json (p1.verdict, reportgen/paper.py, whose checks fail the build when the data stop
// supporting these sentences).
#import "common.typ": *

#let vd = p1.at("verdict", default: none)
#if vd != none [
  *Method choice.* Part II uses Double Dueling DQN, selected from Part I's results. Part I's
  test scores do not single out a method: none of the #vd.n_method_pairs method differences in
  discrete mode excludes zero, and over all #vd.n_pairs comparisons #vd.n_sig do, about the
  #vd.chance chance alone gives. The choice therefore rests on what Part I shows of each
  correction's mechanism. The double target (@eq5) lowers the value estimate where DQN's max is
  noisy: in continuous mode Double DQN's start-state estimate sits
  #vd.q.continuous_dqn_minus_double.by #vd.q.continuous_dqn_minus_double.by_ci below DQN's, and Double DQN is the one method
  that scores above DQN there. The dueling head (@eq7) gives the two highest discrete-mode
  means (#vd.means.discrete.ranked.slice(0, 2).join(" and ")), the mode that, like the robot's
  forward actions, offers a few discrete actions of which most are nearly equivalent much of the
  time (far from obstacles), where learning $V(s)$ once serves them all. Double Dueling DQN combines both
  corrections at no extra cost, and it was never measurably worse than another method.
] else [
  *Method choice.* Part II uses Double Dueling DQN, which combines the double target (@eq5) and
  the dueling head (@eq7) of Part I.
]
