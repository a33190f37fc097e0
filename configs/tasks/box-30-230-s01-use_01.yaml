# Box-200: DexMachina-comparison clip (paper, Table "ARCTIC demonstrations used in the four-hand comparison")
name: box-30-230-s01-use_01
label: Box-200
group: dexmachina
object: box
sequence: s01/box_use_01
start: 30
end: 230
motion_speed: 1.0
