# Ketchup-100: DexMachina-comparison clip (paper, Table "ARCTIC demonstrations used in the four-hand comparison")
name: ketchup-30-130-s01-use_01
label: Ketchup-100
group: dexmachina
object: ketchup
sequence: s01/ketchup_use_01
start: 30
end: 130
motion_speed: 1.0
