# Deliberately unflyable: a 2 m circle in 2 pi s needs 2 m/s^2 of centripetal
# acceleration, more than g = 1, so at the top the reference would need free fall
# (Zddot_d + g <= 0) first at t = asin(1/2) = 0.5236 s. Expected: `planquad check`
# says NOT flyable at t = 0.5240 s; `planquad run` refuses it (exit 1).
name: unflyable
description: "A circle too fast for gravity: refused by check and run"
duration: 10.0
trajectory: {type: circle, radius: 2.0, period: 6.283185307179586}
controller: {feedback: none}
