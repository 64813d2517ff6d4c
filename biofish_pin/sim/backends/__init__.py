"""The two backends of one loop: :mod:`.python` (the readable reference) and :mod:`.compiled`
(the same loop in C++ over Pinocchio's C++)."""
