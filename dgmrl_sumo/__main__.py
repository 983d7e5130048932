from dgmrl_sumo.cli import main

if __name__ == "__main__":  # worker processes (forkserver/spawn) import this module too
    raise SystemExit(main())
