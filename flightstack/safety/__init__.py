"""The safe-mode policy: one pure supervisor (:mod:`.supervisor`)."""
