"""The moving-object task's training windows: each observation's recent history and the true poses ahead."""
