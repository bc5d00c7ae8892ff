"""The search physics: drift of tracers and targets, the sensor, Koopman's balance, the Sobolev
potential, the strategies and the engine that steps them together."""
