"""The paper's task: lemniscate tracking under the paper's disturbance (:mod:`.scenario`),
its tables and figures (:mod:`.report`), the reproduction folder (:mod:`.reproduce`) and the
comparison of every registered law (:mod:`.compare`)."""
