"""Dataset × configuration sweeps (``daaam sweep``): the sweep file (:mod:`.spec`), its steps and
Makefile (:mod:`.plan`), the engines that run them (:mod:`.engines`) and the results table
(:mod:`.results`)."""
