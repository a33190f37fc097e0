# Mixer-170: DexMachina-comparison clip (paper, Table "ARCTIC demonstrations used in the four-hand comparison")
name: mixer-30-200-s01-use_01
label: Mixer-170
group: dexmachina
object: mixer
sequence: s01/mixer_use_01
start: 30
end: 200
motion_speed: 1.0
