"""Natural-language instructions for InstructionNav: generated from a path through a house
(:mod:`crl_bench.instructions.generate`), tokenized with a vocabulary built from the train episodes
(:mod:`crl_bench.instructions.vocab`). Neither module loads the simulator."""
