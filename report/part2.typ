#import "common.typ": *
// Part II's text. Prose is ours; every number comes from data.json (p2, written by
// reportgen/part2.py and part2_facts.py, whose checks stop the build where the data no longer
// support a sentence here).
#let f = p2.facts
#let b = f.budgets
#let pr = f.protocol
// a table, or a line saying why there is none (the label stays, so references hold)
#let tbl-or(t, what, ..args) = if t != none { tbl(t, ..args) } else { emph(what) }

= Part II: robot navigation <sec-p2>
== The environment and its changes
A circular robot (radius #p2.env.robot_radius m, wheel base #p2.env.wheel_base m, wheel speeds
at most #p2.env.max_wheel m/s) drives in a 10 m × 10 m world closed by walls; the _obstacles_
scenario adds boxes, bars and discs (@fig:scen). pymunk integrates the motion and detects
contacts; one step lasts #p2.env.dt s. The brief's #p2.env.n_actions actions are
#p2.env.actions ($(v, omega)$: forward, forward-left, forward-right). `PoseOnly` observes the
unit vector to the goal and the heading divided by $pi$ (3 numbers); `PoseAndLocalMapInline`
appends a flattened occupancy grid centred on the robot. The brief's reward is
$-#p2.env.distance_scale$ × the distance to the goal per step, #p2.env.collision on a collision
and #p2.env.goal on reaching the goal (centre within #p2.env.goal_radius m), both terminal; an
episode lasts at most #p2.env.max_steps steps. With random start and goal (every run trains and
is tested that way) the two are at least #p2.env.min_dist m apart and clear of obstacles.

The brief sets no success level for this part. We set our own targets: success on
#f.targets.empty of held-out start/goal pairs with borders only (`PoseOnly`) and on
#f.targets.obstacles among obstacles (local map), each met only when the whole 95 % interval
over the seeds lies above it.

#fig(data.fig.rn_scenarios, [The two scenarios with the default start (blue) and goal (green).], width: 30%) <fig:scen>

The environment is our implementation of the brief's description and keeps its defaults;
@tab:changes lists every change that any run uses, why we made it, and what we measured before
and after it. In short: sampled starts must be winnable, slow "creeping" turns join the three
actions, the observation is expressed in the robot's frame, and the distance penalty is replaced
by a reward for progress towards the goal with a small time penalty. Every configuration sets
#raw(p2.env_common); @tab:rn-runs gives the settings each has of its own. CarRacing's code is unchanged (Part I's preprocessing, action
sets and early stop are wrappers).
#figure(tbl-or(p2.changes, [no change file (results/robotnav/env_changes.json) is committed],
  size: 5.5pt, cols: (1.1fr, 1fr, 1fr, 1.2fr)), caption: [Every change to the robot
  environment, with the measurement before and after it.]) <tab:changes>

== Method and network
#include "choice.typ"

Every robot agent is Double Dueling DQN (@eq5 with the head of @eq7) on vectors. The value and
advantage streams are two separate MLPs of the `hidden` sizes in @tab:hp-rn, each fed the
whole observation; there is no shared trunk (@fig:rnnet). One variant (`map_net=conv`) first
reads the local map as an image through two convolutions (`map_conv`, 'same' padding) whose
features join the three pose values before the streams.

#fig(data.fig.rn_network, [Q-networks of the robot runs, one per distinct input size and hidden
layout.], width: 60%) <fig:rnnet>

== Training
#if b != none [
  The main configurations train #pr.seeds seeds each (`experiments/part2.toml`): obstacles with
  the local map for #b.map_steps agent steps, and borders only and obstacles with `PoseOnly`
  for #b.pose_steps. Every #pr.val_every steps a run plays its greedy policy on #pr.val_pairs
  fixed validation pairs and keeps the best one as its reported policy ("best"); "final" is the
  last weights. Further configurations change one thing each, on the same seeds: longer
  training, the policy kept by validation success instead of return, and one-factor variants of
  the obstacle-map runs (map size and resolution, a convolution over the map, learning rate,
  soft target updates). The #p2.ablation.len() single-seed ablation runs measure the environment
  changes and appear only in @tab:changes. @tab:rn-runs and @tab:hp-rn give each configuration's budget and settings, @fig:rncurves the
  training returns.
]

#figure(tbl(p2.runs, size: 5.5pt, cols: (auto, 1fr, auto, auto, auto, auto, auto, auto)),
caption: [Robot training per configuration: its own env settings, seeds, budget, and training
returns (means over seeds).]) <tab:rn-runs>
#figure(tbl(p2.hp, size: 5.5pt, cols: (auto, 1fr, 1.5fr)), caption: [Agent settings of the robot
configurations.]) <tab:hp-rn>
#fig(data.fig.rn_curves, [Training return of the main configurations: mean of the seeds with
their range (20-episode rolling mean) and the validation return.], width: 46%) <fig:rncurves>

== Tests with other start and goal positions
#if pr != none [
  Each finished run plays both policies on #pr.test_pairs held-out random start/goal pairs
  (reset seeds from $10^9$ on, never used for training or for choosing the policy), on the
  scenario's default pair and on named hard cases (@tab:hard); @fig:traj draws some of its
  trajectories. A rate is the mean over seeds of each seed's rate, with a 95 % bootstrap
  interval that resamples the seeds, then the pairs within each seed, as in Part I; with one
  seed it covers the pairs only. @tab:tests gives every configuration, @tab:rn-compare the
  differences between configurations on the same pairs.
]
#paras(p2.summary)

#figure(tbl(p2.tests, size: 5.5pt), caption: [Held-out success per configuration and policy
(the final policy for the main configurations only): per seed, and the mean over seeds with
its 95 % bootstrap interval (seeds, then pairs); collision and timeout rates; the default
pair's outcome per seed (S success, C collision, T timeout).]) <tab:tests>

#if b != none [
  *What the local map is worth.* Among obstacles the map is what makes the task solvable:
  #b.map_rate success with it (#b.map) against #b.pose_rate with `PoseOnly` (#b.pose), a
  difference of #b.diff points. #if not b.equal [The two were not trained for the same
  budget (#b.map_steps against #b.pose_steps agent steps). #if b.val != none [At
  #b.val.steps steps, on the same validation pairs, every map run's mean validation return
  (#b.val.map) is already above every `PoseOnly` run's (#b.val.pose), so the gap is not an
  artefact of the longer training.]]
]

#let ro = f.rules.obstacles
#let re = f.rules.empty
#if ro != none [
  *Against a hand-written rule.* A goal seeker that turns towards the goal and drives on once
  aligned (#ro.rule; notebook 02), blind to obstacles, plays the same #ro.n held-out pairs.
  Among obstacles it succeeds on #ro.rule_rate; the learned `PoseOnly` agent (#ro.agent)
  on #ro.agent_rate, a difference of #ro.diff points, #ro.verdict. The learned agent is
  thus no better than the rule: without a map it learns the same strategy, heading for the
  goal and colliding when an obstacle is in the way (the rule collides on #ro.rule_collision of
  the pairs). #if re != none [With borders only the rule reaches #re.rule_rate and the best
  learned agent (#re.agent) #re.agent_rate (#re.diff points: #re.verdict). With the pose as
  the whole state, the rule is already close to optimal and the network learns to approximate
  it.]
]

#figure(tbl(p2.hard, size: 5.5pt, cols: (auto, 1fr)), caption: [Named hard cases per main
configuration: outcome per seed (S success, C collision, T timeout), best policy.]) <tab:hard>
#fig(data.fig.rn_traj, [Greedy trajectories on held-out start/goal pairs and the default pair
(S success, C collision, T timeout).], width: 44%) <fig:traj>

#figure(tbl-or(p2.compare, [no two configurations are evaluated yet], size: 5.5pt),
  caption: [Configurations compared on the same held-out pairs (best policies): the local map
  against `PoseOnly` among obstacles, every other configuration against the main runs of the
  same seeds. Difference in points with its 95 % bootstrap interval (seeds, then pairs,
  resampled on each side).]) <tab:rn-compare>
#if p2.variants != none [#md(p2.variants)]

#let lay = f.layouts
#if lay != none [
  == Generalisation to other worlds <sec-worlds>
  The held-out pairs above are new, but the world is not. We also test on #lay.n_layouts
  generated obstacle layouts that no run trained or validated on (#lay.pairs pairs each), and
  on #lay.brief_pairs pairs of the brief's world (@tab:worlds, @fig:worlds). Intervals resample
  seeds, then layouts, then pairs. #paras(lay.text)
  #figure(tbl(lay.table, size: 6pt), caption: [Success on held-out generated layouts and on the
  brief's world, per training world and budget (best policies).]) <tab:worlds>
  #if lay.fig != none [
    #fig((file: lay.fig, missing: none), [Success per held-out layout (dots: seeds) and
    trajectories on the hardest layouts (green success, red collision, orange
    timeout).], width: 58%) <fig:worlds>
  ]
]

== Discussion
With borders only the pose holds everything the agent needs: the direction to the goal and the
heading fix the turn, which is why a three-line rule does as well as the network. Among
obstacles a `PoseOnly` agent cannot see what is ahead and does not know where it is, so it can
only learn the rule's behaviour; the local map supplies the missing information and lifts
success to our target once trained long enough. #if f.best_final != none [The kept policy
matters: for #f.best_final.label the last weights reach
#f.best_final.final (per seed #f.best_final.final_per_seed) against #f.best_final.best for the
policy kept by validation, a difference of #f.best_final.diff points. The greedy policy
oscillates between good and poor weights late in training, so the validation check is part of
the method, not a detail.] The failures that remain are collisions far more often than timeouts
(@tab:tests); among the named cases (@tab:hard) they occur where an obstacle stands between
start and goal or just in front of the start, where the progress reward first pays for driving
straight at the goal and only later, if at all, for going round.

What we would change next, in order of expected gain:
+ *Reward by path length, not straight-line distance.* Progress measured along the shortest
  free path (a distance map of the world, computed once per layout) stops rewarding a drive into
  the obstacle in front of the goal, the main failure left.
+ *Train on generated worlds.* A policy trained on one layout can learn that layout instead of
  reading its map; drawing a new layout per episode forces it to use the map#if lay != none [;
  @sec-worlds measures how far that carries to the brief's world, whose narrow slits the
  generated layouts leave out]. A wider map view comes with it.
+ *A convolution over the map, trained longer.* The map is an image; treating it as a flat
  vector makes a larger window (`map_size=15`) harder to learn at the same budget. The
  convolutional variant did not pay at 150k steps, but longer training paid for the flat
  network.
+ *Choose the policy on more pairs, by success.* The policy kept by validation is far better
  than the last one; more validation pairs make that choice less noisy.
+ *Memory for `PoseOnly`.* Without a map, an agent with a recurrent state (or a stack of past
  observations) could at least remember the obstacles it touched; a pure `PoseOnly` MLP cannot
  beat the goal seeker.
