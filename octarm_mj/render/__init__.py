"""What a person looks at: offscreen MP4 and PNG frames (:mod:`.video`, :mod:`.encoder`)
and the figures (:mod:`.plots`).

Renders a MuJoCo model and data it is handed, and plots logs; it knows no scenario. May
import :mod:`octarm_mj.util`, :mod:`octarm_mj.model`, :mod:`octarm_mj.control`,
:mod:`octarm_mj.plant` and :mod:`octarm_mj.planning`.
"""
