"""Learning from demonstration (paper section III-B): the method as pure functions
(:mod:`.method`), its input (:mod:`.samples`), the demonstration file (:mod:`.demo_file`),
``cell learn`` (:mod:`.report`) and the learner service (:mod:`.service`).

The package itself imports none of them: a recorder reads and writes files without the
method's numerical stack."""
