"""Imitation learning: VLN-CE's Seq2Seq agent trained by behaviour cloning or DAgger."""
