"""A pose proposal's solve time beside a joint target's; `ikq_sim.bench.pose` does the work."""

from ikq_sim.bench.pose import main

if __name__ == "__main__":
    main()
