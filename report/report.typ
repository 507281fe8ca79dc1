// The report. Prose is ours; every number comes from data.json (written by reportgen from the
// committed runs), and each claim the prose makes of the numbers is checked there
// (reportgen/paper.py: a claim the data stop supporting fails the build).
// Build: python report/build_report.py --committed (fonts: those compiled into the typst wheel).
// build_report.py passes the data as sys.inputs.data (tests compile without touching the file).
#import "common.typ": *

#set document(title: "Deep Q-learning from pixels and for a mobile robot", date: none)
#set page(paper: "a4", margin: (x: 1.6cm, y: 1.3cm), numbering: "1")
#set text(font: "New Computer Modern", size: 9.5pt)
#set par(justify: true)
#set heading(numbering: "1.1")
#set math.equation(numbering: "(1)")
#show heading.where(level: 1): set text(size: 12.5pt)
#show heading.where(level: 2): set text(size: 11pt)
#show raw: set text(font: "DejaVu Sans Mono", size: 8pt)
#show figure.caption: set text(size: 8.5pt)
#show figure.where(kind: table): set figure.caption(position: top)
// Long tables continue on the next page instead of leaving the rest of this one blank.
#show figure.where(kind: table): set block(breakable: true)
#set figure(gap: 0.5em)
// Figures float to the top or bottom of a page instead of leaving the rest of one blank.
#show figure.where(kind: image): set figure(placement: auto)

#let vd = p1.at("verdict", default: none)
#let b = p1.at("best", default: none)
#let tl = p1.at("tail", default: none)
#let cc = p1.at("contrast", default: none)
#let st = p1.study
#let dm(mode, m) = vd.means.at(mode).per.at(m).txt
#let fx(f, x) = st.fx.at(f).at(x)
#let fd(f, x) = [#fx(f, x).diff #fx(f, x).ci]

#align(center)[
  #text(size: 16pt, weight: "bold")[Deep Q-learning from pixels and for a mobile robot] \
  #v(0.2em)
  #text(size: 9pt)[DQN, Double DQN, Dueling DQN and Double Dueling DQN on CarRacing (Part I) and
  a differential-drive robot (Part II)]
]

#if vd != none and b != none [
#block(inset: (x: 1.2em), [
  #set text(size: 9pt)
  *Abstract.* We train the four deep Q-learning variants of the brief on CarRacing from stacked
  camera frames, in discrete and continuous control, #vd.means.discrete.per.at("DQN").seeds
  seeds each at #vd.budget decisions. At that budget the methods do not separate: #vd.n_sig of
  #vd.n_pairs pairwise differences exclude zero, about the #vd.chance chance alone gives; the
  highest mean is #vd.top.method's in #vd.top.mode mode, #vd.top.txt on 100 unseen tracks (standard
  and random colours pooled). The double target of Double DQN does what its derivation predicts,
  placing Double DQN's start-state value estimate #vd.q.continuous_dqn_minus_double.by
  #vd.q.continuous_dqn_minus_double.by_ci below DQN's in continuous mode. With #b.ratio times the budget, a
  better action set and an early end to episodes that skip a tile, a Double DQN agent scores
  #b.tile_skip.txt on 100 unseen standard-colour tracks (#b.tile_skip.seeds seeds), and agents
  trained on random colours from RGB frames score #b.rgb.txt on 100 random-colour tracks. In
  Part II, Double Dueling DQN, chosen from Part I, drives a robot to its goal from its pose alone
  (#p2.facts.rules.empty.agent_rate of held-out start/goal pairs with border walls only) and,
  among obstacles, with a local map, where the pose alone reaches
  #p2.facts.budgets.pose_rate (@sec-p2).
])
]

= Introduction
The assignment asks for deep Q-learning agents that drive Gymnasium's `CarRacing-v3` (the brief's
`CarRacing-v2`) from pixels (Part I) and a mobile robot to a goal (Part II), and for an answer to
*which method performs best, and why*. Part I compares DQN @mnih, Double DQN @vanhasselt, Dueling
DQN @wang and their combination in the environment's discrete mode and, through a finite set of
steering/gas/brake vectors, in its continuous mode; each agent is tested on the brief's ten
scenarios (5 random tracks with standard colours, 5 with random colours) and on 100 further
unseen tracks. Part II uses the method selected from Part I in our own implementation of the
brief's robot environment (Gymnasium interface @gymnasium).

#if vd != none [
*Which method is best, and why.* At the budget of the comparison (#vd.budget decisions, 3
seeds per method and mode) no method is reliably best. In discrete mode none of the
#vd.n_method_pairs method pairs differs (every 95 % interval of the difference includes zero); in
continuous mode DQN is below Double DQN, and across all #vd.n_pairs comparisons #vd.n_sig
intervals exclude zero, close to the #vd.chance expected by chance (@sec-methods). The highest
mean is #vd.top.method's in #vd.top.mode mode (#vd.top.txt)#if vd.second != none [, with
#vd.second next to it].
The reason the methods stay close is that their two corrections address errors that are small
here: in discrete mode every method #strong[under]estimates the start-state value (by
#vd.q.disc_range), so the upward bias that Double DQN removes is absent; in continuous mode,
where DQN's estimate is unbiased and Double DQN's lower
by #vd.q.continuous_dqn_minus_double.by #vd.q.continuous_dqn_minus_double.by_ci, the double target brings the one method difference
that is resolved. What decides the score is the training setup, not the method: the agents that
reach our targets (@sec-best) are Double DQN with a longer training and better actions. Part II
uses Double Dueling DQN, which combines both corrections (@sec-p2).
]

Intervals are 95 % bootstrap intervals over seeds, then test tracks (two levels
@efron @agarwal); $n$ states how many seeds and tracks they rest on. A difference is called
higher or lower only when its interval excludes zero. All numbers are computed from the
committed runs (configuration, episode log, weights, evaluations) by the report's generator,
which also checks every claim the text makes of them.

= Methods <sec-methods-eq>
== Q-learning and its deep variants
Q-learning @watkins estimates the action-value $Q(s, a)$, the expected discounted return of
taking $a$ in $s$ and acting optimally afterwards; the greedy policy picks the best action,
$ pi^*(s) = arg max_(a') Q^*(s, a'). $ <eq1>
The tabular update blends the old estimate with a bootstrapped target, the Bellman equation,
$ Q(s, a) <- (1 - alpha) Q(s, a) + alpha [r + gamma max_(a') Q(s', a')], $ <eq2>
with learning rate $alpha$ and discount $gamma$. DQN @mnih replaces the table by a network with
weights $theta$ and computes the target with a periodically copied *target network* $theta'$:
$ Q(s, a; theta) = r + gamma max_(a') Q(s', a'; theta'), $ <eq3>
$ L(theta) = EE [(r + gamma max_(a') Q(s', a'; theta') - Q(s, a; theta))^2], $ <eq4>
minimised on minibatches of $N_b$ transitions drawn uniformly from a replay memory. The max in
@eq4 both chooses and scores the next action with the same noisy estimate, which biases it
upwards; Double DQN @vanhasselt (after Double Q-learning @hasselt) lets the online net choose and
the target net score:
$ Q(s, a; theta) = r + gamma Q(s', arg max_(a') Q(s', a'; theta); theta'). $ <eq5>
Dueling DQN @wang splits the head into a state value and action advantages,
$ Q(s, a) = V(s) + A(s, a), $ <eq6>
made identifiable by subtracting the mean advantage:
$ Q(s, a; theta) = V(s; theta) + A(s, a; theta) - 1 / (|cal(A)|) sum_(a' in cal(A)) A(s, a'; theta). $ <eq7>
The four methods are two flags of one agent: `double` selects the target of @eq5 instead of
@eq3, `dueling` the head of @eq7; everything else is shared.

== Implementation
*Target and loss.* For a batch, $y = r + gamma (1 - "terminated") Q(s', a^*; theta')$ with
$a^*$ from @eq3 or @eq5. Only a true termination stops bootstrapping: a time limit or the
training-only early stop (@sec-env) truncates the episode and the target still bootstraps. The
loss is Huber or the squared error of @eq4 (@tab:hp-car), gradients are clipped by global norm,
and $theta'$ is copied from $theta$ every `target_update` agent steps. *Replay.* Each frame is
stored once and the stack rebuilt at sample time, never across an episode boundary.
*Exploration.* $epsilon$-greedy, $epsilon$ decayed linearly from `eps_start` to `eps_end` over
`eps_decay_steps` agent steps (@fig:eps). *Reported policy.* Each run keeps its *best* weights:
those with the highest greedy mean return on a fixed set of validation tracks (disjoint from
training and test tracks) where the run validates, else those at the highest 20-episode training
mean; tables say which policy they evaluate. *Evaluation.* Greedy actions, full 1000-frame
episodes, on test tracks disjoint from the training tracks: the brief's 5 + 5 scenarios, and
100 further tracks (50 standard + 50 random colours; 100 + 100 for the long training setup).

= Part I: CarRacing from pixels <sec-p1>
== Environment, preprocessing and action sets <sec-env>
The 96 × 96 RGB frame is converted to grey (RGB for the random-colour best agents), resized and
stacked over the last `frame_stack` decisions; each decision is held for `action_repeat` frames
with the rewards summed (@fig:obs, values in @tab:env-car). The reward is $-0.1$ per frame plus
$1000 \/ N$ per new track tile ($N$ tiles), and $-100$ for leaving the playfield. In discrete
mode the environment's own five actions are used; in continuous mode the agent picks one of a
named set of `[steer, gas, brake]` vectors (@tab:actions). During training only, an episode is
cut after a run of negative-reward decisions (`early_stop_patience`), which skips the long
off-track tails of early episodes; evaluation never cuts.
#if p1.pilot != none [
The continuous set was chosen without learning: a scripted pure-pursuit driver that reads the
car's pose and the track's centre line drove #p1.pilot.n tracks through each set; its best
set, #raw(p1.pilot.best) (#p1.pilot.table.rows.find(r => r.at(0) == p1.pilot.best).at(1),
against #p1.pilot.table.rows.at(0).at(1) through the #p1.pilot.table.rows.at(0).at(0) actions), is
the comparison's continuous mode, and the long training
setup uses `race8`, which keeps full gas.
]

#fig(data.fig.car_obs, [A raw frame and the stacked, preprocessed frames the network sees.], width: 55%) <fig:obs>

#figure(tbl(p1.actions, size: 6.5pt, cols: (auto, 1fr)), caption: [Action sets. The discrete
env's actions are fixed vectors inside the env (its gas is weak); the continuous sets are
ours.]) <tab:actions>



== Network architectures
The convolutional trunk maps the frame stack, scaled to $[0, 1]$, to a feature vector (layers in
@tab:hp-car, `conv`: output channels, kernel, stride per layer, each followed by a ReLU); @fig:net
draws the network all compared runs share (the study's network factor aside). The plain head is
a fully connected layer of `hidden` units and one linear output per action. The dueling head
feeds the same features to two separate streams of that shape, one ending in the scalar $V(s)$
and one in an advantage per action, combined by @eq7 with the mean taken per sample over actions.

#fig(data.fig.car_network, [The Q-networks for CarRacing: the plain head (top) and the dueling
head (bottom); per layer its kernel/stride, output shape and parameters.], width: 58%) <fig:net>

== Hyperparameters
@tab:hp-car lists every agent setting of the runs outside the hyperparameter study, the best
agents included, and @tab:env-car every environment setting, including those left at their
defaults; where runs differ, the value is given per run. Each study run (@sec-study) differs
from its baseline in the one setting its factor names.

#figure(tbl(p1.hp, size: 6pt, cols: (auto, 1fr, 2fr)), caption: [Agent settings of the CarRacing runs.]) <tab:hp-car>
#figure(tbl(p1.env_settings, size: 6pt, cols: (auto, 1fr, 2fr)), caption: [Environment settings of the CarRacing runs.]) <tab:env-car>
#fig(data.fig.car_eps, [Exploration schedules: one line per distinct schedule, ending at the
last logged step; dots are the $epsilon$ logged at episode ends.], width: 70%) <fig:eps>

== Training and rewards per episode <sec-runs>
@tab:runs lists the runs, grouped by method, control mode and training colours (a *setting*,
its seeds pooled), with their budgets; @fig:curves shows the reward per training episode.
#md(p1.goal_text) The brief's bar is therefore easy to pass; the test scores below are the
harder measure. #paras(p1.train_vs_eval)

#figure(tbl(p1.runs, size: 6.2pt, cols: (1.5fr, 1fr, 1fr, 0.9fr, auto, 2.2fr, 1fr, 0.8fr, 0.7fr, 0.8fr, 0.8fr)), caption: [CarRacing training runs, one row per setting (frames, episodes and wall time summed
over its seeds, 20-episode means averaged). Best/last 20-episode means are training returns
(with exploration and the early stop), not test scores.]) <tab:runs>
#fig(data.fig.car_curves, [Training return per episode, 20-episode rolling mean, per control mode
(mean of the seeds, band: min–max); dashed: the brief's 200. A cross marks where a run stopped
before its budget.], width: 94%) <fig:curves>

== Evaluation in the 10 scenarios
@tab:eval gives every setting's test returns, on the brief's ten scenarios and on the 100
further tracks, @tab:scen the ten scenarios one by one, and @fig:eval the intervals.
#paras(p1.eval_text.slice(1))

#figure(tbl(p1.eval, size: 6.2pt), caption: [Test return per episode, mean [95 % bootstrap CI],
per setting and policy. _10-scen._: the brief's 5 + 5 tracks; _large_: the further test tracks
(50 + 50; 100 + 100 for the long setup and the best agents); _n_: seeds × standard + random tracks.]) <tab:eval>
#figure(tbl(p1.per_scenario, size: 6.3pt), caption: [The brief's ten scenarios, return per
episode of the best policy, averaged over a setting's seeds: S1–S5 standard colours, R1–R5
random colours (the same tracks for every run).]) <tab:scen>
#fig(data.fig.car_eval, [Test returns with 95 % bootstrap intervals (best policy) on the further
test tracks; dashed: the brief's 200.], width: 48%) <fig:eval>

== Method comparison <sec-methods>
@tab:campaign gives the four methods in both modes at one budget, @fig:campaign their learning
curves, @tab:methods every pairwise difference and @tab:qgap the bias of their value estimates.
#if vd != none [
*Verdict.* The methods do not separate at #vd.budget decisions. Of the #vd.n_pairs differences in
@tab:methods, #vd.n_sig have an interval that excludes zero (#vd.sig); with #vd.n_pairs
intervals at 95 % each, #vd.chance would exclude zero by chance alone, and #vd.n_sig or more would
with probability #vd.p_chance, so neither is a finding on its own. In discrete mode the means rank
#vd.means.discrete.ranked.join(", ") (#dm("discrete", vd.means.discrete.ranked.at(0)) down to
#dm("discrete", vd.means.discrete.ranked.at(-1))); in continuous mode
#vd.means.continuous.ranked.join(", ").

*Why.* Double DQN is meant to remove the upward bias of the max in @eq3. @tab:qgap measures that
bias directly, as the online net's $max_a Q(s_0, a)$ at the start of a validation episode minus
the discounted return the greedy policy then obtained. In discrete mode all four methods
#strong[under]estimate, by #vd.q.disc_range, and the double target changes nothing measurable
(DQN minus Double DQN: #vd.q.discrete_dqn_minus_double.d1 #vd.q.discrete_dqn_minus_double.ci1).
The underestimate comes from the policy improving faster than its estimates: the returns keep
rising while the estimate, bootstrapped from an older target, trails them (@fig:q). In
continuous mode DQN's estimate is unbiased (#vd.q.continuous.at("DQN").txt) and Double DQN's sits
below it by #vd.q.continuous_dqn_minus_double.by #vd.q.continuous_dqn_minus_double.by_ci\;
there, with #vd.cont_set's partly redundant actions, the max picks up more noise, and that is
where Double DQN's one resolved advantage lies. The dueling head helps when many actions have
similar values, since $V(s)$ is learned once for all of them: on a straight most steering
choices are nearly equivalent. Its two discrete settings have the highest discrete means, but their
lead over DQN and Double DQN is inside the intervals. Between modes, the discrete actions are
weak (@tab:actions), while #raw(vd.cont_set) has more gas; at this budget neither mode is
consistently better (#vd.n_mode_sig of #vd.n_mode_pairs method-wise mode differences resolved).
]
#md(p1.mode_scale)

#if p1.campaign_table != none [
  #figure(tbl(p1.campaign_table, size: 6.3pt), caption: [Settings by experiment: test return per
  episode of the validation-chosen policies; mean (of the seed means) and interquartile mean (of
  all episodes) over the further test tracks (standard and random colours), 95 % bootstrap CI
  over seeds, then tracks (one seed: tracks only).]) <tab:campaign>
]
#if data.fig.car_campaign.file != none [
  #fig(data.fig.car_campaign, [The method comparison's learning curves per control mode and
  method: training return (20-episode rolling mean, solid) and validation return (dashed), mean
  over the seeds with their min–max band; dotted: the brief's 200.], width: 80%) <fig:campaign>
]
#if p1.method_table != none [
  #figure(tbl(p1.method_table, size: 6.3pt), caption: [Pairwise differences of the test mean
  return at one budget: methods within a control mode, then each method's two modes; 95 %
  bootstrap CI over seeds, then tracks.]) <tab:methods>
]
#if p1.q_table != none [
  #figure(tbl(p1.q_table, size: 6.3pt), caption: [Bias of the value estimates per setting: the
  online net's $max_a Q(s_0, a)$ at validation-episode starts minus the discounted return the
  greedy policy then obtained; mean over seeds, 95 % bootstrap CI.]) <tab:qgap>
]
#if data.fig.car_q.file != none [
  #fig(data.fig.car_q, [Predicted $max_a Q(s_0, a)$ at validation-episode starts (solid) against
  the discounted return then obtained (dashed), mean over seeds.], width: 56%) <fig:q>
]

== Effects of the hyperparameters <sec-study>
#if st.at("fx", default: none) != none and st.fx.len() > 0 [
The study varies #st.n_factors factors one at a time around the comparison's Double Dueling
DQN in discrete mode (two values each, seeds #st.seeds.map(str).join(", "), the comparison's
budget of #st.steps decisions; @tab:study, @fig:study). Its score is the mean test return over
the 100 further tracks, which pools the random-colour tracks with the standard ones: the agents
trained on standard colours score far lower on random-colour tracks (@tab:eval), so each score
averages a standard-colour score with a much lower and noisier one, and the study is less
sensitive than its #st.base.tracks tracks suggest. The baseline scores #st.base.txt (#st.base.seeds seeds). Of
#st.n_compared values, #st.n_resolved differ from the baseline, both downwards; #st.chance would
by chance, so they are leads more than findings (probability #st.checks.p_chance of as many or
more by chance).

*Learning rate.* It scales each gradient step. At 5e-05 the agent learns
slowly (area under the validation curve #fx("lr", "5e-05").auc against #st.base_auc) and ends
lower, #fd("lr", "5e-05")\; at 0.0008 it is no worse (#fd("lr", "0.0008")), so the baseline's
#st.base_setting.lr sits at the slow end of a flat range, and the budget, not stability, is the binding limit.
*Frame stack.* A single frame carries no motion: the agent cannot tell its speed or drift,
which matter when braking before a bend. One frame lowers the score, #fd("frame_stack", "1")\;
two frames #fd("frame_stack", "2"). *Action repeat.* It sets how many env frames a decision is
held, and at a fixed #st.steps decisions it also sets the experience: #st.frames.at("2") env
frames at 2, #st.frames.at("4") at 4, #st.frames.at("8") at 8. Repeat 2 has the largest drop,
#fd("action_repeat", "2"), unresolved because its two seeds disagree, and one of them is the only
CarRacing run below the brief's bar (@sec-runs); repeat 8 #fd("action_repeat", "8"). The two
effects (finer control, less driving) are confounded here. *Discount.* $gamma$ sets the horizon,
about $1 \/ (1 - gamma)$ decisions. Neither value differs
(#fd("gamma", "0.95")\; #fd("gamma", "0.999")): the tile reward arrives every few decisions, so
a short horizon loses little. *Replay memory.* A small memory holds only recent,
correlated experience, #fd("buffer_size", "20000")\; 125,000 #fd("buffer_size", "125000").
*Batch size.* 16 and 64: #fd("batch_size", "16")\; #fd("batch_size", "64")\; a larger batch lowers
the gradient's variance at the same number of updates. *Exploration.* $epsilon_"end"$ 0.01 and
0.1: #fd("eps_end", "0.01")\; #fd("eps_end", "0.1")\; decay over 10,000 and 60,000 steps:
#fd("eps_decay_steps", "10000")\; #fd("eps_decay_steps", "60000"). The early stop already ends
most useless exploration, which may be why these settings matter little. *Target update.* Every
250 or 4,000 steps: #fd("target_update", "250")\; #fd("target_update", "4000")\; a rarer copy
slows the bootstrapped target but stabilises it. *Network.* The Nature DQN trunk
#fd("network", "nature") and a deeper head #fd("network", "deep_head"): the smaller trunk
suffices for these frames. In short, within a factor of 4 around the baseline only too little
motion information (one frame) and too slow learning hurt measurably; the other settings are
flat at two seeds, with intervals of about #st.checks.hw (median) that would hide effects of
that size.
#md(st.length)
] else [#paras(st.text)]
#if st.table != none [
  #figure(tbl(st.table, size: 6.3pt), caption: [One-factor-at-a-time study: per value the
  seeds done, the mean return on the further test tracks (standard and random colours pooled)
  with a 95 % bootstrap CI over seeds and tracks, and the mean area under the validation
  curve.]) <tab:study>
]
#if st.at("figure", default: none) != none [
  #fig(st.figure, [Each factor's values: every dot is one seed's mean test return, the bar
  their mean; the baseline (black) is the same runs in every panel.], width: 76%) <fig:study>
]

== Retraining with random colours <sec-random>
The brief asks to retrain the best method with `UseRandomize`. @tab:random compares each
random-colour setting with the same setting trained on standard colours.
#paras(p1.randomized.summary)
A policy trained on the standard grey road and green grass meets a new input distribution when
the colours change, and on random-colour tracks it scores far lower; random-colour training
shows it the variation and generalises, at some cost on standard-colour tracks (@tab:random).
#if cc != none [
*Why RGB frames beat grey ones.* Grey conversion keeps only luminance, and under random colours
road and grass often have nearly the same luminance: on #cc.n_low of the #cc.n random-colour test
tracks the road lies within #cc.below grey levels of the grass. In RGB the same tracks still
separate (median RGB distance #cc.rgb_median_low, against #cc.rgb_median_all over all tracks).
The grey random-colour agent scores #cc.gray_low on those tracks against #cc.gray_rest on the
others; an RGB agent #cc.rgb_low against #cc.rgb_rest#if not cc.rgb_completed [ (its stopped
seed 0, the one the analysis covers)]. The input, not the learner, limits the grey agent.
]
#if p1.randomized.table != none [
  #figure(tbl(p1.randomized.table, size: 6.3pt), caption: [Random-colour training against the
  same setting trained on standard colours: best policies' mean test return per test colours
  (seeds: random / standard), the difference with its 95 % bootstrap CI over seeds and
  tracks.]) <tab:random>
]

== The best agents <sec-best>
#if b != none [
The brief's bar is 200 over the last 20 training episodes and it notes that about 900 is
possible; our targets, #b.target_static on 100 unseen standard-colour tracks and
#b.target_random on 100 unseen random-colour tracks, are our own. The comparison's budget is
far from them, so the long setup trains #b.long.method in continuous mode through
#raw(b.long.set) (full gas) for #b.long.steps decisions (#b.long.frames env frames), with a
#(b.long.buffer)-transition replay memory and $epsilon$ decayed over #b.long.eps steps
(@tab:hp-car). It scores #b.long.static.txt on the standard-colour tracks
(#b.long.static.seeds seeds).

*Standard colours.* The test episodes show why it stops short of 900: replaying them,
#b.laps.long.finished of #b.laps.long.n finished with every tile, while #b.laps.long.left_tiles
came round having missed a tile. CarRacing counts a lap only when every tile is visited, and
tile 0 is already marked at reset (#b.laps.long.tile0 of #b.laps.long.n resets; a known
Gymnasium bug, report \#1269), so a lap that misses one tile drives on to the time limit, paying
$-0.1$ a frame, and training never sees a lap end. Our change ends a training episode as
terminal when the car leaves a tile behind (`tile_skip_stop`; tests run unchanged): the agent
learns that missing a tile ends its income. The *tile-skip agent* scores #b.tile_skip.txt
(#b.tile_skip.seeds seeds × #b.tile_skip.tracks tracks; per seed #b.tile_skip.per_seed),
#b.tile_skip.vs_long.txt above the long setup, and its interval lies above our target of
#b.target_static (low end #b.tile_skip.lo1). Replayed, #b.laps.tile_skip.finished of its
#b.laps.tile_skip.n test episodes finish with every tile. On random colours it scores
#b.tile_skip.other.txt: it never saw them.

*Random colours.* The long setup trained on random colours scores #b.long_rnd.random.txt
(#b.long_rnd.random.seeds seed) on random-colour tracks; with RGB frames instead of grey the
*RGB agents* score #b.rgb.txt (#b.rgb.seeds seeds; per seed #b.rgb.per_seed),
#b.rgb.vs_long.txt above the grey ones, above our target of #b.target_random, and
#b.rgb.other.txt on standard colours#if b.rgb.stopped.len() > 0 [ (#b.rgb.stopped.join(", ")
is left out of these numbers)]. @tab:variations lists the other one-factor variations of the
long setup and @fig:levers their validation curves; none but the tile-skip stop raises the
standard-colour score measurably#if p1.variations.lower.len() > 0 [, and
#p1.variations.lower.join(", ", last: " and ") lower it#if p1.variations.lower_one_seed [ (one seed
each)]]. The
indicator bar shows the speed, which the frames show only through motion.
]
#if tl != none and tl.at("tile_skip", default: none) != none and tl.at("rgb", default: none) != none [
*The tail.* A mean hides the worst tracks. Over its #tl.tile_skip.n test episodes the tile-skip
agent's mean is #tl.tile_skip.mean, but the mean of its worst 5 % (CVaR-5 %,
#tl.tile_skip.n_tail episodes) is #tl.tile_skip.cvar\; for the RGB agents (#tl.rgb.seeds seeds,
#tl.rgb.n random-colour episodes) #tl.rgb.mean and #tl.rgb.cvar. Replaying every tail episode
and classifying what went wrong (@fig:failures): the static agent's #tl.tile_skip.n_cat
episodes below #tl.tile_skip.below all start with too much speed in a bend (a spin-out or
running wide; #tl.tile_skip.overspeed_tail of its #tl.tile_skip.n_tail tail episodes do) and end
with the car standing still on the grass or driving the track backwards: states it rarely met
in training, from which it has no recovery. The RGB agents' #tl.rgb.n_cat catastrophic episodes
mostly begin by driving off the road (#tl.rgb.drove_off) and #tl.rgb.low_rgb of them are on
the 10 % of tracks whose road and grass are closest in RGB: the remaining failures are still
perception. Braking earlier (a speed-aware reward, or more training on bends) and more
contrasting colour spaces are the next changes.
]
#if p1.at("variations", default: none) != none [
  #figure(tbl(p1.variations, size: 6.3pt), caption: [One-factor variations of the long setup
  (standard-colour tracks for the grey setup, random-colour tracks for the RGB setup): test
  mean, the varied setup's mean and seeds, and the difference with its 95 % bootstrap CI over
  seeds, then tracks. A variation with one seed has no seed-to-seed spread in its
  interval.]) <tab:variations>
]
#if data.fig.car_levers.file != none [
  #fig(data.fig.car_levers, [The variations of @tab:variations as they learn: validation mean
  over 10 tracks every 25,000 steps, against the long setup's seeds (black, min–max band). A
  cross marks a run stopped before its budget.], width: 66%) <fig:levers>
]
#if tl != none and tl.figure.file != none [
  #fig(tl.figure, [Failures of the best agents on their test tracks, one per row: the frames
  the car sees around the moment the episode goes wrong (red: the onset), with speed and
  heading off the track. Top: the tile-skip agent spinning out or running wide at speed in a
  bend; bottom: RGB agents leaving the road where road and grass have similar colours.],
  width: 85%) <fig:failures>
]

#include "part2.typ"

= Conclusion <sec-conclusion>
#if vd != none and b != none [
*Compare the results and report which method performs best, and why.* At #vd.budget decisions
no method is reliably best: #vd.n_sig of #vd.n_pairs differences exclude zero, as chance would
give; the highest mean is #vd.top.method's, #vd.top.mode mode (#vd.top.txt). Double DQN's target
lowers the value estimate where DQN's max is noisiest (continuous mode, by
#vd.q.continuous_dqn_minus_double.by), the only place it changes the score; in discrete mode
all methods underestimate and the correction has nothing to remove. *Control modes:* neither
mode is consistently better at that budget; the best agents use continuous control with a
richer action set and a longer training (@sec-best). *Hyperparameters:* too slow a learning rate and a single
frame hurt; the rest is flat within about #st.checks.hw at two seeds (@sec-study). *Rewards per episode
and the 10 scenarios:* every setting's in @fig:curves, @tab:eval and @tab:scen, the best agents'
included; #md(p1.goal_conclusion) *Random colours:* retraining with random colours lifts the
random-colour score far above the standard-colour agent's, at some cost on standard tracks;
RGB frames remove most of the remaining gap, because grey frames lose the road on
low-contrast tracks. *Best agents:* #b.tile_skip.txt (standard colours) and #b.rgb.txt (random
colours), above our own targets of #b.target_static and #b.target_random, with a tail that
over-speed in bends and low road/grass contrast explain.
]
#paras(p2.summary)

*Limitations.* Three seeds per setting (one or two for some variations) leave intervals of
#vd.hw points on the method differences; differences smaller than that are not resolved, and the many
comparisons make a few false positives likely. The hyperparameter study's pooled score mixes
colour kinds, and its action-repeat factor changes the experience as well as the control.
The long setup changed several settings together (budget, replay, exploration, action set), so
their individual shares are not measured. #p1.stopped.len() runs stopped before their budget
and are labelled so in @tab:runs and @tab:eval; #p1.interrupted completed runs were interrupted
once or more and continued from their saved weights with an empty replay memory, which
perturbs their training a little.

#heading(numbering: none)[Appendix: implementation notes]
#[
#set text(size: 8.5pt)
#md(p1.kernels_text) #md(data.bench.text)
]

#[#set text(size: 8pt); #columns(2, bibliography("refs.yml", title: "References", style: "ieee"))]
