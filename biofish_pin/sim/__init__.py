"""The closed loop: its frozen configuration (:mod:`.config`), the backends that run it
(:mod:`.backends`: the readable Python loop and the compiled core), the simulator that checks a
loop once and hands it to a backend (:mod:`.simulator`) and the one result type
(:mod:`.result`)."""
