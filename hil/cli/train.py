"""``curiosity train``: train the curiosity agent (recurrent double DQN, policy.train); ``curiosity
train plot DIR``: its training curves; ``curiosity train ship DIR --as NAME``: ship its agent."""
from __future__ import annotations

import argparse
import json
from pathlib import Path


def _wn_range(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--wn-range takes LO:HI, got {text!r}")
    if not 0.0 <= lo <= hi <= 1.0:
        raise argparse.ArgumentTypeError(f"--wn-range LO:HI needs 0 <= LO <= HI <= 1, got {text!r}")
    return lo, hi


def _setting(text: str) -> tuple[str, object]:
    """``FIELD=VALUE`` for ``--set``: a TrainConfig field of a plain type, VALUE read as that type."""
    import dataclasses

    from policy.train.config import TrainConfig

    field, sep, value = text.partition("=")
    kinds = {f.name: type(f.default) for f in dataclasses.fields(TrainConfig)
             if isinstance(f.default, (bool, int, float, str))}
    if not sep or field not in kinds:
        near = ", ".join(sorted(kinds))
        raise argparse.ArgumentTypeError(f"--set takes FIELD=VALUE with FIELD one of TrainConfig's: {near}; "
                                         f"got {text!r}")
    kind = kinds[field]
    try:
        if kind is bool:
            if value.lower() not in ("true", "false", "1", "0"):
                raise ValueError
            return field, value.lower() in ("true", "1")
        return field, kind(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--set {field}= takes a {kind.__name__}, got {value!r}") from None


#: option dest -> TrainConfig field
FIELDS = {"platform": "platform", "wn": "w_n", "wn_range": "wn_range", "steps": "steps", "seed": "seed",
          "network": "network", "actors": "n_actors", "actor_procs": "actor_procs", "eval_every": "eval_every",
          "checkpoint_every": "checkpoint_every", "prev_action": "prev_action"}


def add_parser(sub) -> None:
    p = sub.add_parser(
        "train", help="train the curiosity agent (recurrent double DQN) on the simulated environment",
        description="Train the curiosity agent on training scenes: R2D2-style recurrent double DQN with "
        "a target network, n-step returns, prioritised sequence replay and heuristic demonstrations "
        "(policy.train; every hyperparameter and its source in policy/train/config.py). Shows a progress "
        "bar, evaluates greedily on validation scenes against Random and the heuristic, writes "
        "metrics.jsonl, checkpoints that resume bit-exactly, and agent.pt/best.pt with JSON cards. "
        "Ctrl-C (or SIGTERM) stops at the end of the current phase with a checkpoint (exit code 130). "
        "'curiosity train plot DIR' draws DIR/training.png from a run's metrics; 'curiosity train checks DIR' "
        "prints its validation checks against the heuristic. 'curiosity train ship DIR "
        "--as NAME' writes the run's best agent (by validation) in half precision with its card to "
        "policy/checkpoints/agent_NAME.pt, where curiosity rollout --policy and the daemon take it; "
        "'curiosity train cap AGENT.pt --max-stays K' sets a shipped agent's stay cap on its card.",
        epilog="examples: curiosity train --platform A --wn 0 --steps 200000 --out out/train/A_wn0 | "
               "curiosity train --resume out/train/A_wn0 --steps 300000 | curiosity train plot out/train/A_wn0 | "
               "curiosity train ship out/train/A_wn0 --as A_wn0 | "
               "curiosity train cap policy/checkpoints/agent_A_wn0.3.pt --max-stays 10")
    p.add_argument("what", nargs="?", choices=["plot", "ship", "checks", "cap"],
                   help="plot: draw the training curves of the run in DIR; ship: copy its agent to policy/checkpoints; "
                   "checks: print its validation checks as multiples of the heuristic's (--json: one line each); "
                   "cap: set the stay cap (--max-stays) of the shipped agent file given as DIR")
    p.add_argument("dir", nargs="?", type=Path, help="the run directory to plot, ship or read the checks of "
                   "(with cap: a shipped agent file)")
    p.add_argument("--as", dest="ship_as", default=None, metavar="NAME",
                   help="with ship: the shipped name, policy/checkpoints/agent_NAME.pt (e.g. A_wn0, B_wn0, A_cond)")
    p.add_argument("--which", default="best", metavar="best|agent|STEP",
                   help="with ship: best.pt (the best of the run's own validation checks, the default), agent.pt "
                   "(the last) or the snapshot at env step STEP (DIR/snapshots/step_STEP.pt)")
    p.add_argument("--epsilon", type=float, default=0.0, metavar="E",
                   help="with ship: the agent acts ε-greedily with this ε wherever it runs (its card's "
                   "act_epsilon; default 0, greedy). Choose it on validation scenes "
                   "(scripts/validate_agents.py --epsilon)")
    p.add_argument("--max-stays", type=int, default=None, metavar="K",
                   help="with ship or cap: after K stays in a row the agent does not stay for one step (its card's "
                   "act_max_stays, read wherever it runs; 0, the default with ship, is no cap). Choose it on "
                   "validation scenes (docs/AGENTS.md, 'A cap on stays in a row')")
    p.add_argument("--break-with", choices=["any", "move"], default="any",
                   help="with ship or cap: what the agent does when its stay cap binds: any (the best other "
                   "action, the default) or move (the best of the four moves; its card's act_stay_break)")
    p.add_argument("--ship-dir", type=Path, default=None, help="with ship: where to write (default policy/checkpoints)")
    p.add_argument("--platform", choices=["A", "B"], default=None, help="platform profile to train for (required "
                   "for a new run): A 2.5 m/s, t_train 0.305 s; B 10 m/s, 2.5 s")
    p.add_argument("--wn", type=float, default=None, help="w_n, the weight of the annoyance penalty (default 0)")
    p.add_argument("--wn-range", type=_wn_range, default=None, metavar="LO:HI",
                   help="train the w_n-conditioned agent: w_n drawn from LO:HI per episode and fed to the network")
    p.add_argument("--steps", type=int, default=None, help="env steps to train for, in all (default: TrainConfig's "
                   "200000); on --resume, raise it to go on")
    p.add_argument("--out", type=Path, default=None, help="run directory (default out/train/<platform>_wn<W>)")
    p.add_argument("--resume", type=Path, default=None, metavar="DIR",
                   help="go on with the run in DIR from its checkpoint (its config; --steps may be raised)")
    p.add_argument("--seed", type=int, default=None, help="the run's seed (default 0)")
    p.add_argument("--network", choices=["paper", "small", "tiny", "cached", "cached_tiny"], default=None,
                   help="network shape: small (the default: it won on validation, docs/AGENTS.md), paper (the "
                        "paper's, 4.3 M parameters), cached (the view's RGB encoded once per scene by the "
                        "trainee's frozen layers: a learner update ~40x cheaper; policy.cached) or tiny, "
                        "cached_tiny (tests; policy.agent.NETWORKS)")
    p.add_argument("--prev-action", action="store_const", const=True, default=None,
                   help="feed the LSTM the previous action, one-hot (as R2D2 does; default off)")
    p.add_argument("--actors", type=int, default=None, help="actors, each with its own env and ε (default 2)")
    p.add_argument("--actor-procs", type=int, default=None,
                   help="worker processes for the actors; 0 runs them in this process (default 1)")
    p.add_argument("--eval-every", type=int, default=None, help="env steps between validations (default 20000)")
    p.add_argument("--checkpoint-every", type=int, default=None, help="env steps between checkpoints (default 20000)")
    p.add_argument("--set", dest="settings", type=_setting, action="append", default=[], metavar="FIELD=VALUE",
                   help="set any other TrainConfig field (policy/train/config.py, each with its source), e.g. "
                   "--set demo_fraction=0.6 --set updates_per_phase=2; repeatable. The run's config.json "
                   "and its cards record it; a resumed run must keep it")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on the last line")
    p.set_defaults(func=run)


def run(args) -> int:
    from hil.cli import UsageError

    if args.what == "plot":
        if args.dir is None:
            raise UsageError("train plot needs the run directory: curiosity train plot DIR")
        from policy.train.plot import plot_run
        print(f"training curves in {plot_run(args.dir)}")
        return 0
    if args.what == "checks":
        if args.dir is None:
            raise UsageError("train checks needs the run directory: curiosity train checks DIR")
        from policy.train.plot import check_rows, format_checks, read_metrics
        try:
            rows = check_rows(read_metrics(args.dir))
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        if not rows:
            raise UsageError(f"{args.dir}: no validation check yet (the first comes after --eval-every env steps)")
        print("\n".join(json.dumps(r) for r in rows) if args.json else format_checks(rows))
        return 0
    if args.what == "cap":
        from policy.train.export import set_max_stays
        if args.dir is None or args.max_stays is None:
            raise UsageError("train cap needs a shipped agent and the cap: curiosity train cap AGENT.pt --max-stays K")
        try:
            card = set_max_stays(args.dir, args.max_stays, args.break_with)
        except (FileNotFoundError, ValueError) as exc:
            raise UsageError(str(exc)) from None
        print(f"{card}: act_max_stays {args.max_stays}" + (" (no cap)" if args.max_stays == 0 else
                                                          f", act_stay_break {args.break_with}"))
        return 0
    if args.what == "ship":
        import re

        from policy.train.export import SHIP_DIR, agent_file, ship_agent
        if args.dir is None or not args.ship_as or not re.fullmatch(r"[A-Za-z0-9_.-]{1,40}", args.ship_as):
            raise UsageError("train ship needs the run directory and a name: curiosity train ship DIR --as A_wn0")
        try:
            dest = ship_agent(args.dir, (args.ship_dir or SHIP_DIR) / f"agent_{args.ship_as}.pt", args.which,
                              args.epsilon, args.max_stays or 0, args.break_with)
        except (FileNotFoundError, ValueError) as exc:
            raise UsageError(str(exc)) from None
        print(f"shipped {agent_file(args.dir, args.which)} as {dest} ({dest.stat().st_size / 2**20:.2f} MB, half "
              f"precision) with {dest.with_suffix('.json').name}")
        return 0
    if args.dir is not None:
        raise UsageError(f"unexpected argument {str(args.dir)!r} (did you mean 'curiosity train plot DIR'?)")
    from hil.cli.extras import require
    require("mujoco")               # the training environment renders its scenes (the sim extra)
    from hil.cli.bench import format_table
    from policy.train.config import TrainConfig
    from policy.train.loop import json_safe, read_run_config, train

    given = {field: getattr(args, dest) for dest, field in FIELDS.items() if getattr(args, dest) is not None}
    for field, value in args.settings:
        if field in given:
            raise UsageError(f"--set {field}= is given twice (by its own option or an earlier --set): keep one")
        given[field] = value
    if args.resume is not None:
        if args.out is not None and args.out.resolve() != args.resume.resolve():
            raise UsageError("--resume DIR goes on in DIR: leave out --out")
        out = args.resume
        cfg = TrainConfig.from_dict({**read_run_config(out).to_dict(), **given})
    else:
        if "platform" not in given:
            raise UsageError("--platform A|B is required for a new run (or --resume DIR)")
        cfg = TrainConfig(**given)
        if args.out is not None:
            out = args.out
        else:
            tag = f"wn{cfg.wn_range[0]:g}-{cfg.wn_range[1]:g}" if cfg.wn_range else f"wn{cfg.w_n:g}"
            out = Path("out") / "train" / f"{cfg.platform}_{tag}"
    summary = train(cfg, out, resume=args.resume is not None, progress=not args.no_progress)
    flat = {k: v for k, v in summary.items() if not isinstance(v, dict)}
    print(format_table(flat))
    if summary.get("last_eval"):
        for name, figures in summary["last_eval"].items():
            print(f"validation {name}: " + ", ".join(f"{k} {v:.4g}" for k, v in figures.items()
                                                      if isinstance(v, float)))
    print(f"run in {out}: agent.pt, best.pt, metrics.jsonl (curiosity train plot {out})")
    if args.json:
        print(json.dumps(json_safe(summary), default=float))
    return 130 if summary.get("interrupted") else 0
