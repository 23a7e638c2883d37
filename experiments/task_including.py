"""The thesis's Chapter 6 proposals for control from pixels, lever by lever: CartPole balance and
the Pendulum swing-up.

The book's joint model (Section 5.7.2 with the prediction term, chapter 5.7) balances the CartPole
from pixels for few of 100 steps (``cartpole_balance.py``), although CEM on the simulator and the
GP on physical states hold it for all 100; on the Pendulum its seeds trail the physical GP's
swing-up by different amounts (``swing_up_returns.py``). The thesis proposes (Sections 5.8 and 6)
multi-step predictions in the training objective, the reward model trained jointly, and a
training scheme that includes the task, collecting data with the current agent. For each system
(``TASKS``: its task's start and what is measured), each lever continues the training of the
book's stored joint model of the first joint seed for the same number of epochs (so that more
training alone is one of the rows), with one change:

- "more epochs": the book's objective on the random sequences (the control);
- "multi-step term": the k-step term (``JointConfig.multistep``, k = ``STEPS_AHEAD``);
- "reward trained jointly": the reward MLP in the objective (``JointConfig.reward``, weight
  ``REWARD_WEIGHT``, PlaNet's);
- "the agent's data": the task-including loop (``training_scheme.task_including_training``) with
  the rounds of ``recipes.scheme_config``: one MPC episode from the task's start with exploration
  noise 0.3 (PlaNet's), added to the sequences, then the round's epochs on all of them;
- "all three": the loop with both terms;
- "PlaNet's action repeat" (CartPole): a joint model of the book's recipe (seed, warm start,
  prediction term, epochs) trained from the start on sequences whose model step repeats each
  action ``PLANET_REPEAT`` times (PlaNet's on cartpole) instead of the system's 3, so that the two
  frames of an observation lie 0.16 s apart instead of 0.06 s; then, like every row, the rounds'
  epochs more. It changes the setup as well as the training: its episodes plan and act at that
  step, so their 100 model steps span 16 s of balancing instead of 6 s;
- "PlaNet's action repeat, all three": that model continued with the loop and both terms;
- "multi-step term from the start" (CartPole): a joint model of the book's recipe trained with the
  k-step term from the warm start on (the "multi-step term" row adds it for the last epochs only),
  then the rounds' epochs more with it.

Each lever is judged on ``control_episodes`` episodes from the task's start (episode e with seed
e, the book's CEM sizes, model steps of the system's action repeat): on CartPole the steps until
the pole first leaves 0.5 rad of upright (``agents.steps_up``, as in ``cartpole_balance.py``), on
the Pendulum the return; with the return, the read-out of every coordinate of the observed state
from the latent state (Section 5.3, relative: 0 read off exactly, 1 no better than the mean), the
image error 1 and 10 steps ahead on the test sequences (Fig. 5.20's measure) and the seconds of
training (the epochs') and of collecting (the agent's planning). ``PLAN`` says which levers each
system's record runs on the first joint seed, and on how many joint seeds the best of them (the
last listed on a tie) then runs, each from that seed's book model (trained first where the store
lacks it). Every seed run is a row.

Writes ``experiments/results/task_including.json``, which chapter 6.3 renders; rows and
checkpoints are kept in ``~/.cache/lgp/experiments/task_including/`` as they are finished.

    LGP_BUDGET=cpu python experiments/task_including.py [--results-dir DIR]
"""
from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
import torch

from lgp_minimal import envs, get_device
from lgp_minimal.agents import BOOK_PROPAGATION, relative_readout, run_episodes, steps_up
from lgp_minimal.data import cache_dir
from lgp_minimal.latent_training import latent_multistep_errors, train_joint
from lgp_minimal.recipes import Recipe, cem_config, joint_recipe, rollouts, scheme_config, training_config
from lgp_minimal.results import cached_row, run_experiment
from lgp_minimal.store import artefact_key
from lgp_minimal.trained_models import get_model
from lgp_minimal.training_scheme import fit_reward, task_including_training

CARTPOLE, PENDULUM = "lgp/CartPole-v0", "lgp/Pendulum-v0"
TASKS = {CARTPOLE: {"task": "balance", "start": "upright", "measure": "steps with the pole up"},
         PENDULUM: {"task": "swing-up", "start": None, "measure": "return"}}
# what the record runs per system: the levers on the first joint seed, and on how many joint seeds
# (the first included) the best of them runs; at cpu each row costs 15-30 min on one core, so the
# record's plan is what one session's two cores could compute (the thesis's protocol would be every
# lever on every seed: raise the counts and rerun, the rows already computed are read from the cache)
PLAN = {CARTPOLE: {"levers": ("more epochs", "multi-step term", "reward trained jointly", "the agent's data",
                              "all three", "PlaNet's action repeat", "PlaNet's action repeat, all three",
                              "multi-step term from the start"),
                   "best_on_seeds": 1},
        PENDULUM: {"levers": ("more epochs", "all three", "the agent's data"), "best_on_seeds": 3}}
STEPS_AHEAD = 5                    # k of the multi-step term: 5 model steps (0.3 s of CartPole, 0.25 s of the Pendulum)
REWARD_WEIGHT = 10.0               # PlaNet's weight of its reward head
HORIZON = 10                       # Fig. 5.20's prediction steps
PLANET_REPEAT = 8                  # PlaNet's action repeat on cartpole: one model step 8 x 0.02 s
ENV_STEP_S = {CARTPOLE: envs.system(CARTPOLE).tau, PENDULUM: envs.system(PENDULUM).dt}   # seconds per env step


def sizes(budget, start=None) -> dict:
    """The loop's rounds and epochs per round (``recipes.scheme_config``); every lever trains
    rounds x epochs epochs."""
    scheme = scheme_config(budget, start)
    return {"rounds": scheme.rounds, "epochs": scheme.epochs}


def levers() -> dict[str, dict]:
    """Each lever: the changes to the joint settings, whether it runs the loop, and (where it has
    them) the changes to the random sequences' collection (``data``) or to the joint settings from
    the first epoch on (``train``), which train its own model."""
    terms = {"multistep": STEPS_AHEAD, "reward": REWARD_WEIGHT}
    planet = {"action_repeat": PLANET_REPEAT}
    return {"more epochs": {"changes": {}, "loop": False},
            "multi-step term": {"changes": {"multistep": STEPS_AHEAD}, "loop": False},
            "reward trained jointly": {"changes": {"reward": REWARD_WEIGHT}, "loop": False},
            "the agent's data": {"changes": {}, "loop": True},
            "all three": {"changes": terms, "loop": True},
            "PlaNet's action repeat": {"changes": {}, "loop": False, "data": planet},
            "PlaNet's action repeat, all three": {"changes": terms, "loop": True, "data": planet},
            "multi-step term from the start": {"changes": {}, "loop": False, "train": {"multistep": STEPS_AHEAD}}}


def base_recipe(env_id: str, name: str, budget, seed: int) -> Recipe:
    """The joint model a lever starts from: the book's of ``seed``, or, for a lever with its own
    data or training settings, the book's recipe with them (trained on first use, then read from
    the cache)."""
    book, lever = joint_recipe(env_id, budget, seed), levers()[name]
    data, train = lever.get("data", {}), lever.get("train", {})
    if not (data or train):
        return book
    label = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in {**data, **train}.items())
    return Recipe(f"{book.name}, {label}", "joint", {**book.config, **train, "data": {**book.config["data"], **data}},
                  book.init_from)


def lever_row(env_id: str, name: str, seed: int, budget, device, folder: Path) -> dict:
    task, lever = TASKS[env_id], levers()[name]
    book = base_recipe(env_id, name, budget, seed)
    first = get_model(book, device=device, progress=False).model
    repeat = book.config["data"]["action_repeat"]
    train, val, test = rollouts(book.config["data"], progress=False)
    base = training_config(book)
    joint = base.replace(**{k: (min(v, train.length) if k == "multistep" else v) for k, v in lever["changes"].items()})
    scheme = scheme_config(budget, task["start"])
    rounds = None
    if lever["loop"]:
        out = task_including_training(env_id, train, val, joint, scheme, cem_config(budget, env_id), first=first, folder=folder,
                                      propagation=BOOK_PROPAGATION, device=device, progress=False)
        model, reward, rounds = out["model"], out["reward"], out["rounds"]
        seconds = sum(r["train_s"] + r["collect_s"] for r in rounds)           # training and collecting
    else:
        model, history = train_joint(env_id, train, val, joint.replace(epochs=scheme.rounds * scheme.epochs),
                                     init_from=first, checkpoint=folder / "joint.pt", device=device, progress=False)
        reward = fit_reward(model, train, joint.seed)
        seconds = float(np.sum(history["epoch_time_s"]))             # as measured, also when resumed
    env = gymnasium.make(env_id)
    runs = run_episodes(env, model, reward, budget, start=task["start"], action_repeat=repeat)
    up = [steps_up(run) for run in runs]
    returns = [float(r["return"]) for r in runs]
    image = latent_multistep_errors(model, test, min(HORIZON, test.length))["image_sse"]
    readout = relative_readout(model, train, test)
    balance = task["task"] == "balance"
    value = float(np.mean(up)) if balance else float(np.mean(returns))
    per_episode = ", ".join(map(str, up)) if balance else ", ".join(f"{r:.1f}" for r in returns)
    system = env_id.split("/")[-1].split("-")[0]
    return {"quantity": f"{system} {task['task']} from pixels, {name}, seed {seed}: {task['measure']} "
                        f"(mean over {len(runs)} episodes{f', of {budget.control_steps}' if balance else ''})",
            "value": value, "thesis": None,
            "note": f"per episode {per_episode}; velocity read-out {readout[-1]:.2f}; image error {image[0]:.1f} "
                    f"(1 step), {image[-1]:.1f} ({len(image)} steps); {seconds / 60:.1f} min",
            "data": {"env_id": env_id, "lever": name, "seed": seed, "steps_up": up, "returns": returns,
                     "readout": [float(v) for v in readout], "image_sse": [float(v) for v in image],
                     "train_seconds": seconds, "joint": joint.fields(), "rounds": rounds, "sizes": sizes(budget, task["start"])}}


def row_key(env_id: str, name: str, seed: int, budget) -> str:
    """A lever's row in the cache: the system and its task, the lever, the seed, the loop's sizes, the
    book model it continues, the planner and the episodes."""
    return artefact_key({"env_id": env_id, "task": TASKS[env_id], "lever": levers()[name], "seed": seed,
                         "sizes": sizes(budget, TASKS[env_id]["start"]), "book": base_recipe(env_id, name, budget, seed).key,
                         "cem": cem_config(budget, env_id).fields(), "episodes": budget.control_episodes,
                         "steps": budget.control_steps})


def measure(budget) -> list[dict]:
    torch.manual_seed(0)
    device = get_device()
    cache = cache_dir() / "experiments" / "task_including"
    rows = []

    def row(env_id, name, seed):
        key = row_key(env_id, name, seed, budget)
        out = cached_row(cache, key, lambda: lever_row(env_id, name, seed, budget, device, cache / key))
        # the seconds of one model step, from the lever's recipe: steps of levers at other action
        # repeats are compared in seconds
        repeat = base_recipe(env_id, name, budget, seed).config["data"]["action_repeat"]
        out["data"]["model_step_s"] = repeat * ENV_STEP_S[env_id]
        print(out["quantity"], out["value"], out["note"], flush=True)
        rows.append(out)
        return out

    first = budget.joint_seeds[0]
    for env_id, plan in PLAN.items():
        found = {name: row(env_id, name, first)["value"] for name in plan["levers"]}
        best = max(reversed(list(found)), key=found.get)          # the last listed wins a tie
        for seed in budget.joint_seeds[1:plan["best_on_seeds"]]:
            row(env_id, best, seed)
    return rows


if __name__ == "__main__":
    run_experiment(__file__, __doc__, measure)
